"""Every fault knob of the mock shows on the host side of the bus."""

from __future__ import annotations

import numpy as np
import pytest

from hiwalk.hal.errors import HalError
from hiwalk.hal.protocol import Fault, Mode
from hiwalk.mock.firmware import AMBIENT_TEMPERATURE
from hiwalk.robot import load_robot

ROBOT = load_robot()
CONTROL_PERIOD = 1.0 / ROBOT.policy_rate_hz

N = len(ROBOT.joints)
INDEX = {name: i for i, name in enumerate(ROBOT.joint_names)}
HOLD_POSE = ROBOT.array("default_position")


def test_drop_rate_loses_about_that_share_of_replies(hanging):
    hanging.mock.faults.drop_rate = 0.3
    cycles = 30
    for _ in range(cycles):
        hanging.cycle(hanging.mit(HOLD_POSE))
    hanging.bus.send(hanging.mit(HOLD_POSE))  # the next command counts the last cycle's missing replies
    assert hanging.bus.stats.lost == hanging.mock.stats.dropped
    assert 0.2 < hanging.mock.stats.dropped / (cycles * N) < 0.4
    assert hanging.bus.stats.received == cycles * N - hanging.mock.stats.dropped


def test_a_reply_delayed_past_its_window_arrives_late_and_is_not_state(hanging):
    hanging.mock.faults.reply_delay_s = 0.005  # past the bus's 4 ms reply window, before the next request
    state = hanging.cycle(hanging.mit(HOLD_POSE))
    assert np.isinf(state.age_s).all()
    hanging.cycle(hanging.mit(HOLD_POSE))
    assert hanging.bus.stats.late == N and hanging.bus.stats.received == N
    assert hanging.bus.stats.lost == N  # the first command went unanswered in time (the second: next request)
    assert np.isinf(hanging.bus.state().age_s).all()


def test_a_deadline_long_enough_catches_delayed_replies(hanging):
    hanging.mock.faults.reply_delay_s = 0.004
    hanging.bus.send(hanging.mit(HOLD_POSE))
    state = hanging.bus.receive(timeout_s=0.01)  # the wait hook advances the mock while replies are owed
    assert (state.age_s <= 0.006).all()
    assert hanging.bus.stats.late == 0


def test_a_silent_motor_is_named_by_probe_and_goes_stale(hanging):
    info = hanging.bus.probe(timeout_s=0.01)
    assert set(info) == set(ROBOT.joint_names)
    assert info["l_knee"].model == ROBOT.joints[INDEX["l_knee"]].motor.model.name
    assert str(info["l_knee"].firmware) == "0.3.3"
    hanging.hold(hanging.mit(HOLD_POSE), 0.1)  # arms the motors' command watchdog

    hanging.mock.faults.silent_motors = ("l_knee",)
    knee = ROBOT.joints[INDEX["l_knee"]].motor
    with pytest.raises(HalError, match=rf"1 of {N} motors: l_knee \({knee.port} id {knee.id}\)"):
        hanging.bus.probe(timeout_s=0.01)
    state = hanging.hold(hanging.mit(HOLD_POSE), 0.2)
    assert state.age_s[INDEX["l_knee"]] > 0.19
    assert np.delete(state.age_s, INDEX["l_knee"]).max() < CONTROL_PERIOD
    # Cut off from commands, the motor itself brakes after its timeout.
    assert hanging.mock.firmware.reported_mode(INDEX["l_knee"]) is Mode.BRAKE


def test_a_fault_code_is_reported_and_the_motor_goes_limp(hanging):
    hanging.mock.faults.fault_codes = {"r_hip_roll": Fault.MOTOR_OVER_TEMPERATURE}
    state = hanging.hold(hanging.mit(HOLD_POSE), 0.1)
    i = INDEX["r_hip_roll"]
    assert state.fault[i] == Fault.MOTOR_OVER_TEMPERATURE
    assert state.mode[i] is Mode.FAULT
    assert state.torque[i] == 0.0
    assert (np.delete(state.fault, i) == Fault.NONE).all()


def test_the_temperature_ramp_shows_in_the_replies(hanging):
    hanging.mock.faults.temperature_ramp_c_per_s = 20.0
    first = hanging.read()
    hanging.hold(hanging.mit(HOLD_POSE), 1.0 - hanging.mock.physics_dt)
    later = hanging.read()
    np.testing.assert_allclose(later.temperature - first.temperature, 20.0 * 1.0, atol=0.5)
    assert first.temperature.min() >= AMBIENT_TEMPERATURE


def test_imu_dropout_stops_the_frames_and_the_age_grows(hanging):
    imu_period = 1 / 500

    def imu_age_after(seconds: float) -> float:
        hanging.hold(hanging.mit(HOLD_POSE), seconds)
        hanging.bus.receive(0)
        return hanging.imu.age_s()

    assert imu_age_after(0.1) <= imu_period + 1e-9
    hanging.mock.faults.imu_dropout = True
    assert imu_age_after(0.3) > 0.29
    hanging.mock.faults.imu_dropout = False
    assert imu_age_after(0.1) <= imu_period + 1e-9


def test_an_unknown_joint_in_a_knob_is_a_clear_error(hanging):
    hanging.mock.faults.silent_motors = ("left_knee",)
    with pytest.raises(ValueError, match=r"MockFaults\.silent_motors: unknown joint 'left_knee'"):
        hanging.mock.advance(hanging.mock.physics_dt)
