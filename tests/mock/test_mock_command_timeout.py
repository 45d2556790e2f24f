"""A silent bus makes the mock's motors brake after the command timeout, latched until STOP or BRAKE."""

from __future__ import annotations

import numpy as np

from hiwalk.hal.bus import JointCommand
from hiwalk.hal.protocol import Fault, Mode
from hiwalk.mock.firmware import BRAKE_DAMPING
from hiwalk.robot import load_robot

ROBOT = load_robot()
N = len(ROBOT.joints)
TIMEOUT_S = ROBOT.can.command_timeout_ms / 1000.0


def _poll(rig):
    """Read every motor's state without commanding it (state requests do not feed the watchdog)."""
    rig.bus.request_state()
    rig.mock.advance(rig.mock.physics_dt)
    return rig.bus.receive(0)


def test_motors_brake_once_the_configured_timeout_passes(hanging):
    hanging.hold(hanging.mit(ROBOT.array("default_position")), 0.2)
    hanging.mock.advance(TIMEOUT_S - 0.03)  # the last command went out just under one period ago
    before = _poll(hanging)
    assert all(mode is Mode.MIT for mode in before.mode)
    assert (before.fault == Fault.NONE).all()

    hanging.mock.advance(0.04)
    after = _poll(hanging)
    assert all(mode is Mode.BRAKE for mode in after.mode)
    assert (after.fault == Fault.COMMUNICATION_TIMEOUT).all()
    # The firmware's torque used the velocity one physics step before the one the simulation holds now.
    motor_velocity = hanging.bus.transmission.joint_to_motor_velocity(hanging.mock.joint_velocities())
    np.testing.assert_allclose(hanging.mock.firmware.torque, -BRAKE_DAMPING * motor_velocity, rtol=0.05,
                               atol=0.01)
    assert np.abs(hanging.mock.firmware.torque).max() > 0.1  # the legs are falling into the brake


def test_the_timeout_latches_until_stop_and_then_mit_works_again(hanging):
    hold = hanging.mit(ROBOT.array("default_position"))
    hanging.hold(hold, 0.1)
    hanging.mock.advance(TIMEOUT_S + 0.02)
    latched = hanging.cycle(hold)
    assert all(mode is Mode.BRAKE for mode in latched.mode)
    assert hanging.mock.stats.refused == N

    hanging.cycle(JointCommand.idle(Mode.STOP, N))
    resumed = hanging.cycle(hold)
    assert all(mode is Mode.MIT for mode in resumed.mode)
    assert (resumed.fault == Fault.NONE).all()


def test_set_command_timeout_changes_when_the_motors_give_up(hanging):
    hanging.bus.set_command_timeout(300)
    hanging.hold(hanging.mit(ROBOT.array("default_position")), 0.1)
    hanging.mock.advance(0.2)
    assert all(mode is Mode.MIT for mode in _poll(hanging).mode)
    hanging.mock.advance(0.12)
    assert all(mode is Mode.BRAKE for mode in _poll(hanging).mode)
