"""Logged against simulated: each cycle's measured joint positions and velocities minus the simulation's at the
same time, in units of POSITION_SCALE and VELOCITY_SCALE (a mujoco.sysid ModifyResidualFn)."""

from __future__ import annotations

import mujoco
import numpy as np
from mujoco import sysid

from hiwalk.robot import Robot

POSITION_SCALE = 0.01  # rad: a residual of 1 is this much position error
VELOCITY_SCALE = 0.2  # rad/s


def signal_mapping(n: int) -> dict[str, tuple[sysid.SignalType, np.ndarray]]:
    """The measured layout: every joint's position, then every joint's velocity (model order)."""
    return {"position": (sysid.SignalType.CustomObs, np.arange(n)),
            "velocity": (sysid.SignalType.CustomObs, np.arange(n, 2 * n))}


class JointResidual:
    """The simulation starts at the log's first time of the segment (its time 0, the first reading)."""

    def __init__(self, robot: Robot, model: mujoco.MjModel) -> None:
        self.n = len(robot.joints)
        self.columns = np.array([1 + model.joint(name).qposadr[0] for name in robot.joint_names]
                                + [1 + model.nq + model.joint(name).dofadr[0] for name in robot.joint_names])

    def predicted(self, state: np.ndarray, times: np.ndarray) -> np.ndarray:
        """The simulated positions and velocities at the log's `times`, linear between physics steps (each
        state row is the state after a step, its time first)."""
        sim_times = times[0] + state[:, 0]
        return np.stack([np.interp(times, sim_times, state[:, c]) for c in self.columns], axis=1)

    def __call__(self, params: sysid.ParameterDict, predicted: sysid.TimeSeries, measured: sysid.TimeSeries,
                 model: mujoco.MjModel, return_pred_all: bool, *, state: np.ndarray, **_: object
                 ) -> tuple[np.ndarray, sysid.TimeSeries, sysid.TimeSeries]:
        values = self.predicted(state, measured.times)
        error = measured.data - values
        error[:, :self.n] /= POSITION_SCALE
        error[:, self.n:] /= VELOCITY_SCALE
        return error.ravel(), sysid.TimeSeries(measured.times, values, measured.signal_mapping), measured
