"""The joint <-> motor transmission: inverses both ways, the ankle linkage, signs, offsets, power balance."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from hiwalk.hal.transmission import Transmission
from hiwalk.robot import load_robot

ROBOT = load_robot()
N = len(ROBOT.joints)
INDEX = {name: i for i, name in enumerate(ROBOT.joint_names)}
vectors = arrays(np.float64, (N,), elements=st.floats(-10, 10))
batches = arrays(np.float64, (3, 2, N), elements=st.floats(-10, 10))


def _with_offsets(robot, offsets: dict[str, float]):
    joints = tuple(
        dataclasses.replace(j, motor=dataclasses.replace(j.motor, zero_offset=offsets.get(j.name, 0.0)))
        for j in robot.joints
    )
    return dataclasses.replace(robot, joints=joints)


OFFSET_ROBOT = _with_offsets(ROBOT, {"l_hip_yaw": 0.3, "l_ankle_pitch": -0.2, "l_ankle_roll": 0.7})


@pytest.fixture(scope="module", params=[ROBOT, OFFSET_ROBOT], ids=["config", "with-offsets"])
def transmission(request) -> Transmission:
    return Transmission(request.param)


@settings(max_examples=50, deadline=None)
@given(q=st.one_of(vectors, batches))
def test_positions_round_trip_both_ways(q):
    for t in (Transmission(ROBOT), Transmission(OFFSET_ROBOT)):
        np.testing.assert_allclose(t.motor_to_joint_position(t.joint_to_motor_position(q)), q, atol=1e-9)
        np.testing.assert_allclose(t.joint_to_motor_position(t.motor_to_joint_position(q)), q, atol=1e-9)


@settings(max_examples=50, deadline=None)
@given(v=st.one_of(vectors, batches))
def test_velocities_and_torques_round_trip_both_ways(v):
    t = Transmission(ROBOT)
    np.testing.assert_allclose(t.motor_to_joint_velocity(t.joint_to_motor_velocity(v)), v, atol=1e-9)
    np.testing.assert_allclose(t.joint_to_motor_velocity(t.motor_to_joint_velocity(v)), v, atol=1e-9)
    np.testing.assert_allclose(t.motor_to_joint_torque(t.joint_to_motor_torque(v)), v, atol=1e-9)
    np.testing.assert_allclose(t.joint_to_motor_torque(t.motor_to_joint_torque(v)), v, atol=1e-9)


@settings(max_examples=50, deadline=None)
@given(qdot=vectors, tau=vectors)
def test_power_is_the_same_on_both_sides(qdot, tau):
    t = Transmission(ROBOT)
    joint_power = tau @ qdot
    motor_power = t.joint_to_motor_torque(tau) @ t.joint_to_motor_velocity(qdot)
    assert motor_power == pytest.approx(joint_power, abs=1e-9)


def test_ankle_linkage_maps_pitch_and_roll_as_the_config_says(transmission):
    for side in ("l", "r"):
        a, b = INDEX[f"{side}_ankle_pitch"], INDEX[f"{side}_ankle_roll"]
        m = np.zeros(N)
        m[a], m[b] = 0.3, 0.1
        m_raw = transmission.joint_to_motor_position(np.zeros(N)) + m * _directions()
        q = transmission.motor_to_joint_position(m_raw)
        assert q[a] == pytest.approx((0.3 + 0.1) / 2)
        assert q[b] == pytest.approx((0.3 - 0.1) / 2)
        others = np.delete(q, [a, b])
        np.testing.assert_allclose(others, 0.0, atol=1e-12)


def _directions() -> np.ndarray:
    return np.array([j.motor.direction for j in ROBOT.joints], dtype=float)


def test_direction_and_zero_offset_of_a_plain_joint():
    t = Transmission(OFFSET_ROBOT)
    i = INDEX["l_hip_yaw"]  # direction -1, offset 0.3 in OFFSET_ROBOT
    q = np.zeros(N)
    q[i] = 0.5
    assert t.joint_to_motor_position(q)[i] == pytest.approx(0.3 - 0.5)
    j = INDEX["l_hip_pitch"]  # direction +1, no offset
    q[j] = -0.4
    assert t.joint_to_motor_position(q)[j] == pytest.approx(-0.4)


def test_motor_torques_reach_the_ankle_joints_through_the_transpose():
    t = Transmission(ROBOT)
    a, b = INDEX["l_ankle_pitch"], INDEX["l_ankle_roll"]
    tau_m = np.zeros(N)
    tau_m[a], tau_m[b] = 2.0, 1.0  # raw motor torques; undo the signs to read the linkage
    tau_m_signed = tau_m * _directions()
    tau_q = t.motor_to_joint_torque(tau_m_signed)
    assert tau_q[a] == pytest.approx(3.0)  # both motors push pitch
    assert tau_q[b] == pytest.approx(1.0)  # their difference rolls


def test_motor_gains_give_the_joint_stiffness_asked_for():
    t = Transmission(ROBOT)
    kp, kd = ROBOT.array("kp"), ROBOT.array("kd")
    kp_m, kd_m = t.joint_to_motor_gains(kp, kd)
    # Motor PD with gains kp_m seen from the joints: tau_q = T^T K_m T (q_des - q), T = J^-1.
    T = t.joint_to_motor_matrix
    np.testing.assert_allclose(T.T @ np.diag(kp_m) @ T, np.diag(kp), atol=1e-9)
    np.testing.assert_allclose(T.T @ np.diag(kd_m) @ T, np.diag(kd), atol=1e-9)
    a = INDEX["r_ankle_pitch"]
    assert kp_m[a] == pytest.approx(kp[a] / 2)


def test_joint_torque_limits_double_at_the_ankles():
    t = Transmission(ROBOT)
    motor_limits = np.array([j.motor.model.torque_limit for j in ROBOT.joints])
    joint_limits = t.motor_torque_limits_in_joint_space(motor_limits)
    for name in ("l_ankle_pitch", "l_ankle_roll", "r_ankle_pitch", "r_ankle_roll"):
        assert joint_limits[INDEX[name]] == pytest.approx(2 * motor_limits[INDEX[name]])
    knee = INDEX["l_knee"]
    assert joint_limits[knee] == pytest.approx(motor_limits[knee])
