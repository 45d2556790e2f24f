"""The walking fit: armature, damping, friction loss, gain and delay per motor model from the contact-free cycles
of walking runs (hiwalk.sysid.walking's equation), with mujoco.sysid's optimiser and confidence intervals.

Per cycle and free joint the residual is the equation's imbalance, the motor's impulse as the PD law at the
wire's gains and targets gives it (the targets held, delayed by `delay`), stepped as the motors step it (every
`physics_dt` h, on the step's starting state):

    gain (kp (h sum p*_i - S_p) - kd S_v) - damping dp - armature dv - frictionloss T sign(v) - R

with S_p, S_v the step sums of position and velocity between the two rows (hiwalk.sysid.stepping), projected off
the cycle's base velocity change (hiwalk.sysid.walking). At 1 kHz the step sums matter: the PD law integrated
continuously put kd h (30 % of a 5047's armature) into the armature and kp h / 2 into the damping.

Linear in every term but the delay; the optimiser (the same mujoco.sysid least squares as the hung fit, over the
same Parameters) finds the delay with them, and its Jacobian gives the intervals.
"""

from __future__ import annotations

import io
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from mujoco import sysid

from hiwalk.robot import Robot
from hiwalk.sysid.parameters import TERMS, fit_parameters, motor_groups, nominal_vector, parameter_name, si_values
from hiwalk.sysid.runs import WalkingLog
from hiwalk.sysid.stepping import step_sums
from hiwalk.sysid.walking import CycleTerms, cycle_terms, projectors, rigid_model
from hiwalk.sysid.wire import wire_gains, wire_targets

RESIDUAL_SCALE = 1e-3  # N m s: a residual of 1 is this much impulse over a cycle
FD_STEP = 1e-4  # fit units: the residual is smooth (no simulation)
MAX_GAP = 1.5  # a cycle longer than this many times the usual one spans a gap in the log
MIN_CYCLES = 50  # free (cycle, joint) pairs per motor model below which its terms are not determined


class NotObservableError(ValueError):
    """The walking runs leave a motor model without contact-free cycles; the message names it."""


@dataclass(frozen=True)
class WalkingFit:
    values: dict[str, dict[str, float]]  # motor model -> term -> SI value
    intervals: dict[str, dict[str, float]]  # motor model -> term -> 95 % half-width (SI)
    nominal: dict[str, dict[str, float]]  # robot.yaml's
    torque_rms_before: np.ndarray  # (n,) N m: the cycles' mean torque imbalance at robot.yaml's motors
    torque_rms_after: np.ndarray  # (n,) at the identified ones (nan: a joint with no free cycle)
    cycles: dict[str, int]  # motor model -> (cycle, joint) pairs fitted
    traces: list[dict[str, np.ndarray]]  # per run: times (k,), free (k, n), the rigid body's and the motors' (k, n) N m
    iterations: int
    seconds: float
    cpu_seconds: float


class _Run:
    """One run's cycle terms with what the residual needs precomputed: the projections, the held wire targets'
    running integral."""

    def __init__(self, robot: Robot, log: WalkingLog, terms: CycleTerms) -> None:
        self.terms, self.times, self.log = terms, log.times, log
        steps = np.diff(log.times)
        self.free = terms.free & (steps < MAX_GAP * np.median(steps))[:, None]
        self.projector = projectors(replace(terms, free=self.free))
        self.targets = wire_targets(robot, log.targets)
        self.area = np.concatenate([np.zeros((1, self.targets.shape[1])),
                                    np.cumsum(self.targets[:-1] * steps[:, None], 0)])

    def step_targets(self, joints: np.ndarray, delay: float, steps: int) -> np.ndarray:
        """(k, steps, len(joints)) each physics step's mean target, the targets held from their row's time plus
        `delay` (a step the target changes in gets the blend: the fit's delay is not bound to the step)."""
        grid = self.times[:-1, None] + np.diff(self.times)[:, None] * np.arange(steps + 1) / steps - delay
        k = np.clip(np.searchsorted(self.times, grid, side="right") - 1, 0, len(self.times) - 1)
        area = self.area[k][..., joints] + self.targets[k][..., joints] * (grid - self.times[k])[..., None]
        return np.diff(area, axis=1) / (np.diff(self.times)[:, None, None] / steps)


class WalkingResidual:
    """mujoco.sysid's residual function, `(x, params) -> (residuals, predicted, measured)`, over the runs."""

    def __init__(self, robot: Robot, runs: Sequence[_Run], physics_dt: float) -> None:
        self.robot, self.runs, self.physics_dt = robot, runs, physics_dt
        self.weights = np.ones(len(robot.joints))  # per joint: 1 / its imbalance's spread (reweighted fits)
        self.kp, self.kd = wire_gains(robot)
        self.groups = {model: np.array([robot.joint_names.index(j.name) for j in joints])
                       for model, joints in motor_groups(robot).items()}

    @staticmethod
    def imbalance(run: _Run, modelled: np.ndarray) -> np.ndarray:
        """(k, n) the equation's imbalance left after each cycle's best base velocity change (0 off the free)."""
        # off the free entries anything (a row with a reading missing gives nan): 0 before the projection
        return np.einsum("kij,kj->ki", run.projector, np.where(run.free, modelled - run.terms.rigid_impulse, 0.0))

    def modelled(self, run: _Run, values: dict[str, dict[str, float]]) -> np.ndarray:
        """(k, n) the impulse the motor model leaves for the rigid body (the equation's left side)."""
        t, log = run.terms, run.log
        steps = max(1, round(float(np.median(np.diff(run.times))) / self.physics_dt))
        h = (np.diff(run.times) / steps)[:, None]
        out = np.zeros_like(t.rigid_impulse)
        for model, joints in self.groups.items():
            v = values[model]
            targets = run.step_targets(joints, v["delay"], steps)
            kp, kd = self.kp[joints], self.kd[joints]
            position_sum, velocity_sum = step_sums(
                (log.positions[:-1, joints], log.velocities[:-1, joints]),
                (log.positions[1:, joints], log.velocities[1:, joints]), targets,
                t.inertia[:, joints] + v["armature"], v["gain"], kp, kd, v["damping"], h)
            dp, dv = t.position_change[:, joints], t.velocity_change[:, joints]
            out[:, joints] = (v["gain"] * (kp * (targets.sum(1) * h - position_sum) - kd * velocity_sum)
                              - v["damping"] * dp - v["armature"] * dv - v["frictionloss"] * t.slip_time[:, joints])
        return out

    def __call__(self, x: np.ndarray, params: sysid.ParameterDict
                 ) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray]]:
        """x (p,) or, as mujoco's finite differences ask, (p, batch): residuals (r,) or (r, batch) per run."""
        if x.ndim == 2:
            columns = [self(column, params)[0] for column in x.T]
            return [np.stack(per_run, axis=1) for per_run in zip(*columns, strict=True)], [], []
        params.update_from_vector(x)
        values = si_values(params, self.robot)
        residuals, predicted, measured = [], [], []
        for run in self.runs:
            modelled = self.modelled(run, values)
            residuals.append((self.imbalance(run, modelled) * self.weights)[run.free] / RESIDUAL_SCALE)
            predicted.append(modelled)
            measured.append(run.terms.rigid_impulse)
        return residuals, predicted, measured


def _torque_rms(residual: WalkingResidual, params: sysid.ParameterDict) -> np.ndarray:
    _, predicted, _ = residual(params.as_vector(), params)
    sq = np.zeros(len(residual.robot.joints))
    count = np.zeros(len(residual.robot.joints))
    for run, p in zip(residual.runs, predicted, strict=True):
        error = residual.imbalance(run, p) / np.diff(run.times)[:, None]
        sq += np.where(run.free, error**2, 0.0).sum(0)
        count += run.free.sum(0)
    with np.errstate(invalid="ignore"):
        return np.sqrt(sq / count)


def identify_walking(robot: Robot, logs: Sequence[WalkingLog], *, physics_dt: float = 0.001,
                     terms: tuple[str, ...] = tuple(TERMS), max_iters: int = 30) -> WalkingFit:
    """Fit `terms` per motor model to the free cycles of walking logs, from robot.yaml's values."""
    started, cpu_started = time.perf_counter(), time.process_time()
    model = rigid_model(robot)
    runs = [_Run(robot, log, cycle_terms(model, robot, log)) for log in logs]
    residual = WalkingResidual(robot, runs, physics_dt)
    for name, joints in residual.groups.items():
        if (count := sum(int(run.free[:, joints].sum()) for run in runs)) < MIN_CYCLES:
            raise NotObservableError(f"motor model {name}: {count} contact-free cycles of its joints in these runs "
                                     f"(at least {MIN_CYCLES}: walk longer, or excite the hung robot)")
    params = fit_parameters(robot, terms)
    fitted, result = sysid.optimize(params, residual, optimizer="mujoco", verbose=False, max_iters=max_iters,
                                    eps=FD_STEP, output=io.StringIO())
    seconds, cpu_seconds = time.perf_counter() - started, time.process_time() - cpu_started
    residuals, _, _ = residual(fitted.as_vector(), fitted)
    _, half_widths = sysid.calculate_intervals(residuals, result.jac)
    nominal_params = params.copy()
    nominal_params.update_from_vector(nominal_vector(params, robot))
    before = _torque_rms(residual, nominal_params)
    after = _torque_rms(residual, fitted)
    names = list(fitted.keys())
    intervals, cycles = {}, {}
    for name, joints in motor_groups(robot).items():
        motor = joints[0].motor.model
        intervals[name] = {term: float(half_widths[names.index(parameter_name(name, term))])
                           * TERMS[term].scale(motor) for term in terms}
        cycles[name] = int(sum(run.free[:, residual.groups[name]].sum() for run in runs))
    values = si_values(fitted, robot)
    traces = []
    for run in runs:
        modelled, cycle = residual.modelled(run, values), np.diff(run.times)[:, None]
        # the rigid body's, with the base velocity change that fits the cycle best (the projection's)
        rigid = modelled - residual.imbalance(run, modelled)
        traces.append({"times": run.times[:-1], "free": run.free, "measured": rigid / cycle, "after": modelled / cycle})
    return WalkingFit(values, intervals, si_values(nominal_params, robot), before, after, cycles, traces,
                      len(result.extras.get("objective", [])), seconds, cpu_seconds)
