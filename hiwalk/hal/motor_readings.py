"""Each motor's last good reading (position, velocity, torque, temperature, fault, mode, and when it was asked
for), the plausibility check a fresh reply passes before it replaces one, and the joint-space state built from
them."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from hiwalk.hal.protocol import Mode, MotorState
from hiwalk.hal.transmission import Transmission
from hiwalk.robot import Robot

PLAUSIBLE_MARGIN_RAD = 0.2  # a joint can pass its robot.yaml limit a little (compliance, stops); not this far
PLAUSIBLE_TEMPERATURE_C = (-40.0, 150.0)  # outside this a motor's thermometer reads garbage


@dataclass
class JointState:
    """The latest reply of every motor in joint space; per-motor fields are indexed like the joints."""

    position: np.ndarray  # rad; nan until the motor (both motors for an ankle joint) answered
    velocity: np.ndarray  # rad/s
    torque: np.ndarray  # Nm
    temperature: np.ndarray  # °C of motor i; nan if never read (the query does not carry it)
    fault: np.ndarray  # fault byte of motor i
    age_s: np.ndarray  # seconds since the request motor i's last good reading answered; inf if never
    mode: list[Mode | None]
    stamp: float  # clock() when the state was assembled
    # The longest motor i has gone without a command lately: since the last one went out, or between it and
    # the one before, whichever is longer (nan before the first: the motors' watchdog starts with it). Whether
    # a command arrived shows in the replies: a motor whose watchdog fired reports a fault.
    command_gap_s: np.ndarray | None = None
    bad_readings: np.ndarray | None = None  # implausible replies of motor i in a row since its last good one
    foreign_commands: str | None = None  # another controller's command frames heard so far (bus_guard.py)


class MotorReadings:
    """Per-motor arrays in the robot's joint order (one motor a joint)."""

    def __init__(self, robot: Robot, transmission: Transmission) -> None:
        self.robot, self.transmission = robot, transmission
        n = len(robot.joints)
        self.position = np.full(n, np.nan)
        self.velocity = np.full(n, np.nan)
        self.torque = np.full(n, np.nan)
        self.temperature = np.full(n, np.nan)
        self.fault = np.zeros(n, dtype=int)
        self.mode: list[Mode | None] = [None] * n
        self.replied_at = np.full(n, -np.inf)  # the request the last good reading answered
        self.commanded_at = np.full(n, np.nan)  # the last command sent to each motor
        self.last_gap = np.full(n, np.nan)  # between that command and the one before
        self.bad = np.zeros(n, dtype=int)
        # Which joints a missing motor makes unknown: a nan motor must not spread through the linkage's zeros.
        self._depends = np.abs(transmission.motor_to_joint_matrix) > 0
        self._position_range = self._motor_position_range()
        self._velocity_limit = np.array([j.motor.model.velocity_limit for j in robot.joints])

    def commanded(self, now: float) -> None:
        """A command went out to every motor at `now`."""
        self.last_gap = now - self.commanded_at
        self.commanded_at[:] = now

    def record(self, i: int, reply: MotorState, requested_at: float) -> bool:
        """Motor i's fresh reply to the request sent at `requested_at`: kept if plausible (False: it is not, and
        the last good reading stays)."""
        position, temperature = reply.position, reply.temperature
        if position is not None:
            low, high = self._position_range[i]
            if not (low <= position <= high and abs(reply.velocity) <= self._velocity_limit[i]
                    and math.isfinite(reply.torque)):
                self.bad[i] += 1
                return False
        if temperature is not None and not PLAUSIBLE_TEMPERATURE_C[0] <= temperature <= PLAUSIBLE_TEMPERATURE_C[1]:
            self.bad[i] += 1
            return False
        self.bad[i] = 0
        if position is not None:
            self.position[i], self.velocity[i] = position, reply.velocity
            self.torque[i] = reply.torque
        if temperature is not None:
            self.temperature[i] = temperature
        if reply.mode is not None:
            self.mode[i] = reply.mode
        self.fault[i] = reply.fault
        self.replied_at[i] = requested_at
        return True

    def joint_state(self, now: float) -> JointState:
        t = self.transmission
        known = ~np.isnan(self.position)
        unknown_joint = self._depends @ ~known > 0

        def to_joint(values: np.ndarray, mapping: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
            result = mapping(np.where(known, values, 0.0))
            result[unknown_joint] = np.nan
            return result

        return JointState(
            position=to_joint(self.position, t.motor_to_joint_position),
            velocity=to_joint(self.velocity, t.motor_to_joint_velocity),
            torque=to_joint(self.torque, t.motor_to_joint_torque),
            temperature=self.temperature.copy(),
            fault=self.fault.copy(),
            age_s=now - self.replied_at,
            mode=list(self.mode),
            stamp=now,
            command_gap_s=np.fmax(now - self.commanded_at, self.last_gap),
            bad_readings=self.bad.copy(),
        )

    def _motor_position_range(self) -> np.ndarray:
        """(n, 2): each motor's shaft range over the joints' robot.yaml ranges widened by the margin; the
        transmission is linear, so the extremes sit at the corners of the joint box."""
        limits = np.array([j.position_limits for j in self.robot.joints])
        low, high = limits[:, 0] - PLAUSIBLE_MARGIN_RAD, limits[:, 1] + PLAUSIBLE_MARGIN_RAD
        matrix = self.transmission.joint_to_motor_matrix
        ends = np.stack([matrix * low, matrix * high])
        offset = self.transmission.zero_offset
        return np.stack([ends.min(axis=0).sum(axis=1) + offset, ends.max(axis=0).sum(axis=1) + offset], axis=1)
