"""Fixtures: a mock robot and a motor bus on private virtual channels, in lockstep (the bus clock is
simulated time and the bus's wait hook advances the mock), hanging or standing."""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, contextmanager
from dataclasses import dataclass

import numpy as np
import pytest

from hiwalk.hal.bus import JointCommand, JointState, MotorBus
from hiwalk.hal.imu import CanImu
from hiwalk.hal.protocol import Mode
from hiwalk.mock import MockFaults, MockRobot
from hiwalk.mock.actuators import ActuatorModel
from hiwalk.robot import Robot, load_robot

_ROBOT = load_robot()
_runs = itertools.count()


def _private_channels() -> dict[str, str]:
    """Virtual channels are process-wide: each rig gets its own names."""
    run = next(_runs)
    return {port: f"mock-test-{run}-{port}" for port in _ROBOT.can.ports}


@dataclass
class Rig:
    mock: MockRobot
    bus: MotorBus
    imu: CanImu

    @property
    def control_period(self) -> float:
        return 1.0 / self.mock.robot.policy_rate_hz

    def mit(self, position: np.ndarray) -> JointCommand:
        """An MIT command to `position` (joint space) with the configured gains."""
        robot = self.mock.robot
        n = len(robot.joints)
        return JointCommand(Mode.MIT, np.asarray(position, dtype=float), np.zeros(n), np.zeros(n),
                            robot.array("kp"), robot.array("kd"))

    def cycle(self, command: JointCommand) -> JointState:
        """The deploy loop's lockstep period: send, one physics step, read the replies, rest of the period."""
        self.bus.send(command)
        self.mock.advance(self.mock.physics_dt)
        state = self.bus.receive(0)
        self.mock.advance(self.control_period - self.mock.physics_dt)
        return state

    def read(self) -> JointState:
        """A state request, one physics step, its replies: the temperature comes with these only."""
        self.bus.request_state()
        self.mock.advance(self.mock.physics_dt)
        return self.bus.receive(0)

    def hold(self, command: JointCommand, seconds: float) -> JointState:
        state = self.cycle(command)
        for _ in range(round(seconds / self.control_period) - 1):
            state = self.cycle(command)
        return state


@contextmanager
def _rig(
    initial: str = "hanging",
    faults: MockFaults | None = None,
    bus_robot: Robot = _ROBOT,
    one_to_many: bool = False,
    actuators: ActuatorModel | None = None,
) -> Iterator[Rig]:
    channels = _private_channels()
    mock = MockRobot(_ROBOT, channels=channels, initial=initial, faults=faults, actuators=actuators)
    imu = CanImu(clock=lambda: mock.sim_time)
    bus = MotorBus(bus_robot, interface="virtual", channels=channels, clock=lambda: mock.sim_time, imu=imu,
                   wait=lambda _: mock.advance(mock.physics_dt), one_to_many=one_to_many, stamp=lambda t: t)
    with mock, bus:
        yield Rig(mock, bus, imu)


@pytest.fixture
def make_rig() -> Callable[..., AbstractContextManager[Rig]]:
    """`with make_rig(initial, faults, bus_robot, one_to_many, actuators) as rig:` for a differently configured rig."""
    return _rig


@pytest.fixture
def channels() -> dict[str, str]:
    return _private_channels()


@pytest.fixture
def hanging() -> Iterator[Rig]:
    with _rig("hanging") as rig:
        yield rig


@pytest.fixture
def standing() -> Iterator[Rig]:
    with _rig("standing") as rig:
        yield rig
