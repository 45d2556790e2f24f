"""The firmware's torque law per mode, and that it follows every change of command, timeout and fault at once."""

import numpy as np
import pytest

from hiwalk.hal.protocol import Mode, MotorCommand
from hiwalk.mock.firmware import BRAKE_DAMPING, MotorFirmware

TIMEOUT_S = 0.1
LIMIT_NM = 10.0
POSITION = np.array([0.1, -0.2, 0.3, 0.05])
VELOCITY = np.array([1.0, -2.0, 0.5, -0.25])
MIT = MotorCommand(Mode.MIT, position=0.4, velocity=0.2, torque=0.5, kp=8.0, kd=0.6)


def mit_torque(i: int) -> float:
    return MIT.kp * (MIT.position - POSITION[i]) + MIT.kd * (MIT.velocity - VELOCITY[i]) + MIT.torque


@pytest.fixture
def firmware() -> MotorFirmware:
    return MotorFirmware(np.full(4, LIMIT_NM), np.full(4, 30.0), TIMEOUT_S)


def test_each_mode_applies_its_law(firmware):
    for i, command in enumerate((MIT, MotorCommand(Mode.BRAKE), MotorCommand(Mode.STOP))):
        assert firmware.command(i, command, now=0.0)
    torque = firmware.step(POSITION, VELOCITY, now=0.001)
    np.testing.assert_allclose(torque, [mit_torque(0), -BRAKE_DAMPING * VELOCITY[1], 0.0, 0.0])


def test_a_new_command_acts_from_the_next_step(firmware):
    firmware.command(0, MIT, now=0.0)
    assert firmware.step(POSITION, VELOCITY, now=0.001)[0] == pytest.approx(mit_torque(0))
    firmware.command(0, MotorCommand(Mode.BRAKE), now=0.002)
    assert firmware.step(POSITION, VELOCITY, now=0.002)[0] == pytest.approx(-BRAKE_DAMPING * VELOCITY[0])
    firmware.command(0, MotorCommand(Mode.STOP), now=0.003)
    assert firmware.step(POSITION, VELOCITY, now=0.003)[0] == 0.0


def test_the_torque_saturates_at_the_motor_limit(firmware):
    firmware.command(0, MotorCommand(Mode.MIT, position=5.0, kp=100.0), now=0.0)
    firmware.command(1, MotorCommand(Mode.MIT, position=-5.0, kp=100.0), now=0.0)
    torque = firmware.step(POSITION, VELOCITY, now=0.001)
    assert torque[:2].tolist() == [LIMIT_NM, -LIMIT_NM]


def test_a_silent_motor_brakes_just_after_its_timeout_and_the_others_keep_their_law(firmware):
    firmware.command(0, MIT, now=0.0)
    firmware.command(1, MIT, now=0.05)
    assert firmware.step(POSITION, VELOCITY, now=TIMEOUT_S)[0] == pytest.approx(mit_torque(0))
    torque = firmware.step(POSITION, VELOCITY, now=TIMEOUT_S + 0.001)
    assert torque[0] == pytest.approx(-BRAKE_DAMPING * VELOCITY[0])
    assert torque[1] == pytest.approx(mit_torque(1))
    assert firmware.timed_out.tolist() == [True, False, False, False]  # never commanded: never armed
    assert firmware.step(POSITION, VELOCITY, now=0.05 + TIMEOUT_S + 0.001)[1] == pytest.approx(
        -BRAKE_DAMPING * VELOCITY[1])


def test_a_later_command_moves_the_timeout_on(firmware):
    firmware.command(0, MIT, now=0.0)
    firmware.step(POSITION, VELOCITY, now=0.01)
    firmware.command(0, MIT, now=0.09)
    assert firmware.step(POSITION, VELOCITY, now=0.15)[0] == pytest.approx(mit_torque(0))
    assert not firmware.timed_out[0]


def test_an_injected_fault_disables_the_output_until_cleared(firmware):
    firmware.command(0, MIT, now=0.0)
    firmware.inject_faults(np.array([0x20, 0, 0, 0]))
    assert firmware.step(POSITION, VELOCITY, now=0.001)[0] == 0.0
    assert firmware.reported_mode(0) is Mode.FAULT
    firmware.inject_faults(np.zeros(4, dtype=int))
    assert firmware.step(POSITION, VELOCITY, now=0.002)[0] == pytest.approx(mit_torque(0))
