"""The fit: mujoco.sysid's optimiser (its own least squares, finite differences batched through the rollout)
over the run segments, its confidence intervals at the optimum, and the simulation before and after."""

from __future__ import annotations

import io
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from mujoco import sysid

from hiwalk.robot import Robot
from hiwalk.sysid.model import actuator_order, hanging_spec
from hiwalk.sysid.parameters import (
    TERMS,
    fit_parameters,
    motor_groups,
    nominal_vector,
    parameter_name,
    si_values,
)
from hiwalk.sysid.residuals import JointResidual, signal_mapping
from hiwalk.sysid.rollouts import HangingRollout, initial_state
from hiwalk.sysid.runs import Segment
from hiwalk.sysid.wire import wire_targets

FD_STEP = 1e-3  # fit units: finite differences well above the solver's tolerance (friction loss is a constraint)
# relative step at which the optimiser stops: the iterations after it changed the values by less than 0.01 %
STEP_TOLERANCE = 1e-4


@dataclass(frozen=True)
class Fit:
    values: dict[str, dict[str, float]]  # motor model -> term -> SI value
    intervals: dict[str, dict[str, float]]  # motor model -> term -> 95 % half-width (SI)
    nominal: dict[str, dict[str, float]]  # robot.yaml's
    position_rms_before: np.ndarray  # (n,) rad, every segment together
    position_rms_after: np.ndarray
    traces: list[dict[str, np.ndarray]]  # per segment: times, measured, before, after positions (k, n)
    iterations: int
    seconds: float  # wall time of the fit
    cpu_seconds: float  # every thread's CPU time: what the fit costs on a machine shared with other work


def _sequences(robot: Robot, segments: Sequence[Segment], physics_dt: float) -> sysid.ModelSequences:
    spec = hanging_spec(robot, physics_dt)
    model = spec.compile()
    if actuator_order(model, robot) != list(range(len(robot.joints))):
        raise ValueError(f"{robot.mjcf_path}: actuators are not in robot.yaml's joint order")
    n = len(robot.joints)
    return sysid.ModelSequences(
        robot.name, spec, [s.name for s in segments], [initial_state(model, robot, s) for s in segments],
        [sysid.TimeSeries(s.times, wire_targets(robot, s.targets),
                          sysid.TimeSeries.compute_all_control_mapping(model)) for s in segments],
        [sysid.TimeSeries(s.times, np.hstack([s.positions, s.velocities]), signal_mapping(n)) for s in segments],
        allow_missing_sensors=True)


def _residual_fn(robot: Robot, segments: Sequence[Segment], physics_dt: float, threads: int | None
                 ) -> tuple[sysid.ModelSequences, object]:
    sequences = _sequences(robot, segments, physics_dt)
    return sequences, sysid.build_residual_fn(
        models_sequences=[sequences], custom_rollout=HangingRollout(robot, physics_dt),
        modify_residual=JointResidual(robot, sequences.gt_model), resample_true=False,
        n_threads=threads or os.cpu_count() or 1)


def identify(robot: Robot, segments: Sequence[Segment], *, physics_dt: float = 0.001,
             terms: tuple[str, ...] = tuple(TERMS), warm_start_s: float | None = 10.0, max_iters: int = 20,
             refine_iters: int = 1, threads: int | None = None, progress: io.TextIOBase | None = None) -> Fit:
    """Fit `terms` per motor model: first on each segment's first `warm_start_s` (most of the way from robot.yaml's
    values at a fraction of the cost), then `refine_iters` iterations on all of it."""
    output = progress or io.StringIO()
    params = fit_parameters(robot, terms)
    started, cpu_started = time.perf_counter(), time.process_time()
    if warm_start_s is not None and max(s.times[-1] - s.times[0] for s in segments) > warm_start_s:
        _, warm_fn = _residual_fn(robot, [s.window(warm_start_s) for s in segments], physics_dt, threads)
        warm, _ = sysid.optimize(params, warm_fn, optimizer="mujoco", verbose=False, max_iters=max_iters,
                                 eps=FD_STEP, xtol=STEP_TOLERANCE, output=output)
        params.update_from_vector(warm.as_vector())
        max_iters = refine_iters
    _, residual_fn = _residual_fn(robot, segments, physics_dt, threads)
    fitted, result = sysid.optimize(params, residual_fn, optimizer="mujoco", verbose=False, max_iters=max_iters,
                                    eps=FD_STEP, xtol=STEP_TOLERANCE, output=output)
    seconds, cpu_seconds = time.perf_counter() - started, time.process_time() - cpu_started
    residuals, after, _ = residual_fn(fitted.as_vector(), fitted)
    _, half_widths = sysid.calculate_intervals(residuals, result.jac)

    nominal_params = params.copy()
    nominal_params.update_from_vector(nominal_vector(params, robot))
    _, before, measured = residual_fn(nominal_params.as_vector(), nominal_params)
    n = len(robot.joints)
    # one list per segment, one entry per candidate (here one)
    traces = [{"times": m[0].times, "measured": m[0].data[:, :n], "before": b[0].data[:, :n],
               "after": a[0].data[:, :n]} for m, b, a in zip(measured, before, after, strict=True)]

    def rms(key: str) -> np.ndarray:
        error = np.concatenate([t["measured"] - t[key] for t in traces])
        return np.sqrt(np.mean(error**2, axis=0))

    intervals: dict[str, dict[str, float]] = {}
    names = list(fitted.keys())
    for model, joints in motor_groups(robot).items():
        motor = joints[0].motor.model
        intervals[model] = {name: float(half_widths[names.index(parameter_name(model, name))])
                            * TERMS[name].scale(motor) for name in terms}
    return Fit(si_values(fitted, robot), intervals, si_values(nominal_params, robot), rms("before"), rms("after"),
               traces, len(result.extras.get("objective", [])), seconds, cpu_seconds)
