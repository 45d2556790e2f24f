"""The hung robot simulated under a run's logged targets, for mujoco.sysid (its CustomRolloutFn).

The targets the log holds change once a cycle (the policy rate) and act on the motors `delay` later. Each
physics step gets the target's mean over the step, so a delay that is not a whole number of steps still moves
the result smoothly (the optimiser differentiates it) and a whole one gives the motors' own step-wise target.
The delays are per joint (its motor model's) and come from each candidate's parameters, so one batch of
rollouts (mujoco.rollout, threaded) serves every column of a finite-difference Jacobian.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import mujoco
import numpy as np
from mujoco import sysid

from hiwalk.robot import Robot
from hiwalk.sysid.parameters import delays
from hiwalk.sysid.runs import Segment


def held_targets(times: np.ndarray, targets: np.ndarray, delay_s: np.ndarray, t0: float, dt: float,
                 steps: int) -> np.ndarray:
    """(steps + 1, n): each physics step's mean target, step s spanning t0 + [s, s + 1] dt; joint j's target k
    acts over [times[k], times[k + 1]) + delay_s[j] (the first one before that too)."""
    grid = t0 + dt * np.arange(steps + 2)
    # integral of the held target from times[0] on, at each row time: the same for any delay
    area = np.concatenate([np.zeros((1, targets.shape[1])), np.cumsum(targets[:-1] * np.diff(times)[:, None], 0)])
    out = np.empty((steps + 1, targets.shape[1]))
    for j in range(targets.shape[1]):
        shifted = grid - delay_s[j]
        k = np.clip(np.searchsorted(times, shifted, side="right") - 1, 0, len(times) - 1)
        integral = area[k, j] + targets[k, j] * (shifted - times[k])
        out[:, j] = np.diff(integral) / dt
    return out


def initial_state(model: mujoco.MjModel, robot: Robot, segment: Segment) -> np.ndarray:
    """The hung robot at the segment's first reading (at rest: the excitation starts from standing still)."""
    qpos = np.zeros(model.nq)
    qvel = np.zeros(model.nv)
    for i, name in enumerate(robot.joint_names):
        joint = model.joint(name)
        qpos[joint.qposadr[0]] = segment.positions[0, i]
        qvel[joint.dofadr[0]] = segment.velocities[0, i]
    return sysid.create_initial_state(model, qpos, qvel)


class HangingRollout:
    """mujoco.sysid's custom rollout: the run's row-rate targets, held and delayed per candidate, simulated."""

    def __init__(self, robot: Robot, dt: float) -> None:
        self.robot, self.dt = robot, dt

    def controls(self, control: sysid.TimeSeries, delay_s: np.ndarray) -> sysid.TimeSeries:
        times = control.times
        steps = math.ceil((times[-1] - times[0]) / self.dt) + 1
        ctrl = held_targets(times, control.data, delay_s, times[0], self.dt, steps)
        return sysid.TimeSeries(times[0] + self.dt * np.arange(steps + 1), ctrl, control.signal_mapping)

    def __call__(self, *, models: Sequence[mujoco.MjModel], datas: Sequence[mujoco.MjData],
                 control_signal: Sequence[sysid.TimeSeries], initial_states: Sequence[np.ndarray],
                 param_dicts: Sequence[sysid.ParameterDict], **mappings) -> Sequence[sysid.SystemTrajectory]:
        per_model = len(control_signal) // len(param_dicts)
        controls = [self.controls(signal, delays(param_dicts[i // per_model], self.robot))
                    for i, signal in enumerate(control_signal)]
        return sysid.sysid_rollout(models=models, datas=datas, control_signal=controls,
                                   initial_states=initial_states, **mappings)
