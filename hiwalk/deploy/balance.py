"""Ankle balance for the states in which PD holds the robot on its feet without the policy.

A joint-space PD hold keeps the joints near their targets but does nothing about the base: a Hi held at its
default pose is an inverted pendulum whose only restoring force is the ankles' stiffness, lightly damped by their
kd. Handed over from a walking policy with a little momentum, it sways back 13 deg in lockstep and falls over a
UDP bus whose replies are 4-5 ms old (docs/deploy.md, "Ending a session"). The ankle strategy of human balance
closes that loop on the IMU: each ankle's target leans into the base's tilt and its rate,

    dq_pitch = k_angle * pitch + k_rate * omega_y,    dq_roll = k_angle * roll + k_rate * omega_x,

each clipped to +-max_offset_rad (robot.yaml `stance_balance`; left out, PD acts alone). With the foot flat on
the floor an ankle joint turns by minus the base's tilt, so these offsets stiffen and damp the tilt itself, on
top of the joints' own PD. The offsets are joint targets like any other: they go through the safety layer with
the rest of the command.
"""

from __future__ import annotations

import numpy as np

from hiwalk.observation import quat_to_rpy
from hiwalk.robot import Robot, StanceBalance


def ankle_offsets(quaternion: np.ndarray, gyro: np.ndarray, config: StanceBalance) -> tuple[float, float]:
    """(pitch, roll) ankle target offsets in rad from the base's orientation (w, x, y, z) and body rates."""
    roll, pitch, _ = quat_to_rpy(np, np.asarray(quaternion, dtype=float))
    limit = config.max_offset_rad
    pitch_offset = np.clip(config.k_angle * pitch + config.k_rate * gyro[1], -limit, limit)
    roll_offset = np.clip(config.k_angle * roll + config.k_rate * gyro[0], -limit, limit)
    return float(pitch_offset), float(roll_offset)


class AnkleBalance:
    """Adds `ankle_offsets` to the ankle joints of a full-body target (model order); the gains are robot.yaml's
    `stance_balance`."""

    def __init__(self, robot: Robot, config: StanceBalance) -> None:
        self.config = config
        names = robot.joint_names
        self.pitch = np.array([names.index(a.pitch) for a in robot.parallel_ankles], dtype=int)
        self.roll = np.array([names.index(a.roll) for a in robot.parallel_ankles], dtype=int)

    def apply(self, target: np.ndarray, quaternion: np.ndarray, gyro: np.ndarray) -> np.ndarray:
        pitch_offset, roll_offset = ankle_offsets(quaternion, gyro, self.config)
        balanced = np.array(target, dtype=float)
        balanced[self.pitch] += pitch_offset
        balanced[self.roll] += roll_offset
        return balanced
