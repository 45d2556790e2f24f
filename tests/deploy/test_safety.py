"""The safety layer on synthetic states: the filter's guarantees, every trip, and Pinocchio's gravity torque
checked against MuJoCo's for a tilted, twisted pose."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hiwalk.deploy.safety import SafeBus, SafeCommand, SafetyConfig, SafetyLayer, TripCause
from hiwalk.hal.bus import JointCommand, JointState
from hiwalk.hal.imu_frames import ImuSample
from hiwalk.hal.protocol import Fault, Mode
from hiwalk.robot import load_robot

ROBOT = load_robot()
N = len(ROBOT.joints)
PERIOD = 1.0 / ROBOT.policy_rate_hz
DEFAULT = ROBOT.array("default_position")
KP, KD = ROBOT.array("kp"), ROBOT.array("kd")
UPRIGHT = ImuSample((1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 9.81), 0, 0)


def joint_state(position=DEFAULT, velocity=None, **changes) -> JointState:
    fields = dict(position=np.array(position, dtype=float), velocity=np.zeros(N) if velocity is None
                  else np.array(velocity, dtype=float), torque=np.zeros(N), temperature=np.full(N, 35.0),
                  fault=np.zeros(N, dtype=int), age_s=np.full(N, 0.001), mode=[Mode.MIT] * N, stamp=0.0,
                  command_gap_s=np.full(N, 0.001), bad_readings=np.zeros(N, dtype=int))
    fields.update(changes)
    return JointState(**fields)


@pytest.fixture(scope="module")
def safety() -> SafetyLayer:
    return SafetyLayer(ROBOT, PERIOD)


def test_only_the_safety_layer_makes_safe_commands(safety):
    with pytest.raises(TypeError, match="made by SafetyLayer only"):
        SafeCommand(Mode.MIT, DEFAULT, KP, KD, object())
    safety.assess(joint_state(), UPRIGHT, 0.0)
    command, _ = safety.mit(DEFAULT, KP, KD)
    with pytest.raises(ValueError, match="read-only"):
        command.command.position[0] = 3.0


class RecordingBus:
    def __init__(self) -> None:
        self.sent: list[JointCommand] = []

    def send(self, command: JointCommand) -> None:
        self.sent.append(command)


def test_the_loops_bus_refuses_a_command_that_skipped_the_filter(safety):
    raw = RecordingBus()
    bus = SafeBus(raw)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="SafeCommand only"):
        bus.send(JointCommand(Mode.MIT, DEFAULT, np.zeros(N), np.zeros(N), KP, KD))  # type: ignore[arg-type]
    bus.send(safety.brake())
    assert [c.mode for c in raw.sent] == [Mode.BRAKE]


def test_targets_are_clamped_into_the_soft_limits(safety):
    knee = ROBOT.joint_names.index("l_knee")
    pose = DEFAULT.copy()
    pose[knee] = 0.2
    safety.assess(joint_state(position=pose), UPRIGHT, 0.0)
    safety.brake()  # no previous target: the rate limit starts from the measured pose
    target = pose.copy()
    target[knee] = -1.0  # the knee's limit is 0.0
    command, report = safety.mit(target, KP, KD)
    assert report.position_clamped[knee] and report.position_clamped.sum() == 1
    assert command.command.position[knee] == pytest.approx(0.0 + SafetyConfig().soft_margin_rad)


def test_a_target_moves_at_most_velocity_limit_times_period_per_cycle(safety):
    safety.assess(joint_state(), UPRIGHT, 0.0)
    safety.brake()
    hip = ROBOT.joint_names.index("l_hip_pitch")
    target = DEFAULT.copy()
    target[hip] = 1.2
    step = safety.velocity_limit[hip] * PERIOD
    first, report = safety.mit(target, np.zeros(N), KD)  # kp 0: nothing for the effort limit to do
    second, _ = safety.mit(target, np.zeros(N), KD)
    assert report.rate_limited[hip]
    assert first.command.position[hip] == pytest.approx(DEFAULT[hip] + step)
    assert second.command.position[hip] == pytest.approx(DEFAULT[hip] + 2 * step)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-4.0, 4.0), min_size=N, max_size=N), st.lists(st.floats(-3.0, 3.0), min_size=N,
                                                                         max_size=N))
def test_every_filtered_target_is_within_limits_and_its_torque_estimate_within_effort(offsets, velocities):
    safety = SafetyLayer(ROBOT, PERIOD)
    state = joint_state(velocity=velocities)
    assert safety.assess(state, UPRIGHT, 0.0) is None
    command, report = safety.mit(DEFAULT + np.array(offsets), KP, KD)
    target = command.command.position
    assert np.all(target >= safety.soft_lower - 1e-12) and np.all(target <= safety.soft_upper + 1e-12)
    inside = (state.position >= safety.soft_lower) & (state.position <= safety.soft_upper)
    assert np.all(np.abs(target - state.position)[inside] <= safety.velocity_limit[inside] * PERIOD + 1e-9)
    assert np.all(np.abs(report.torque_estimate) <= safety.effort_limit + 1e-6)
    estimate = KP * (target - state.position) - KD * state.velocity + safety.gravity_torque()
    assert np.allclose(report.torque_estimate, estimate)


def test_a_target_that_would_exceed_the_effort_limit_is_pulled_back_to_it(safety):
    knee = ROBOT.joint_names.index("l_knee")
    velocity = np.zeros(N)
    velocity[knee] = -2.0
    safety.assess(joint_state(velocity=velocity), UPRIGHT, 0.0)
    safety.mit(DEFAULT, KP, KD)
    target = DEFAULT.copy()
    target[knee] += 0.39  # 60 Nm/rad x 0.39 rad + 1.5 Nm s/rad x 2 rad/s = 26.4 Nm: over 24 Nm
    command, report = safety.mit(target, KP, KD)
    assert report.effort_limited[knee] and not report.rate_limited[knee]
    assert report.torque_estimate[knee] == pytest.approx(safety.effort_limit[knee])
    assert DEFAULT[knee] < command.command.position[knee] < target[knee]


def test_gravity_torque_matches_mujoco_for_a_tilted_base_and_a_twisted_waist():
    model = mujoco.MjModel.from_xml_path(str(ROBOT.mjcf_path))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("default").id)
    pose = DEFAULT.copy()
    pose[ROBOT.joint_names.index("waist_yaw")] = 0.4
    pose[ROBOT.joint_names.index("l_shoulder_pitch")] = -0.8
    qpos = [model.joint(name).qposadr[0] for name in ROBOT.joint_names]
    dofs = [model.joint(name).dofadr[0] for name in ROBOT.joint_names]
    data.qpos[qpos] = pose
    tilt = np.zeros(4)
    mujoco.mju_euler2Quat(tilt, [0.3, -0.2, 1.0], "xyz")
    data.qpos[3:7] = tilt
    mujoco.mj_forward(model, data)  # zero velocity: qfrc_bias is the gravity torque alone
    sensor = model.sensor("imu_quat")
    quaternion = tuple(data.sensordata[sensor.adr[0]:sensor.adr[0] + 4])
    imu = ImuSample(quaternion, (0.0, 0.0, 0.0), (0.0, 0.0, 9.81), 0, 0)

    safety = SafetyLayer(ROBOT, PERIOD)
    assert safety.assess(joint_state(position=pose), imu, 0.0) is None
    pelvis = data.xmat[model.body(ROBOT.links.base).id].reshape(3, 3)
    assert np.allclose(safety.base_rotation, pelvis, atol=1e-6)
    assert safety.tilt == pytest.approx(math.acos(pelvis[2, 2]))
    assert np.allclose(safety.gravity_torque(), data.qfrc_bias[dofs], atol=1e-3)
    assert np.abs(data.qfrc_bias[dofs]).max() > 0.5  # a pose whose gravity load is not trivially zero


def tilted_imu(angle: float) -> ImuSample:
    about_x = (math.cos(angle / 2), math.sin(angle / 2), 0.0, 0.0)
    return ImuSample(about_x, (0.0, 0.0, 0.0), (0.0, 0.0, 9.81), 0, 0)


@pytest.mark.parametrize(("state", "imu", "imu_age", "cause", "joint"), [
    (joint_state(fault=np.eye(N, dtype=int)[3] * int(Fault.MOTOR_OVER_TEMPERATURE)), UPRIGHT, 0.0,
     TripCause.MOTOR_FAULT, "l_knee"),
    (joint_state(age_s=np.where(np.arange(N) == 5, 0.081, 0.001)), UPRIGHT, 0.0,
     TripCause.STALE_MOTOR, "l_ankle_roll"),
    (joint_state(command_gap_s=np.where(np.arange(N) == 5, 0.081, 0.001)), UPRIGHT, 0.0,
     TripCause.OVERRUN, "l_ankle_roll"),
    (joint_state(bad_readings=np.where(np.arange(N) == 3, 5, 0)), UPRIGHT, 0.0,
     TripCause.IMPLAUSIBLE, "l_knee"),
    (joint_state(), None, math.inf, TripCause.STALE_IMU, None),
    (joint_state(), UPRIGHT, 0.05, TripCause.STALE_IMU, None),
    (joint_state(velocity=np.where(np.arange(N) == 7, np.nan, 0.0)), UPRIGHT, 0.0,
     TripCause.NON_FINITE, "r_hip_roll"),
    (joint_state(temperature=np.where(np.arange(N) == 12, 71.0, 40.0)), UPRIGHT, 0.0,
     TripCause.OVER_TEMPERATURE, "waist_yaw"),
    (joint_state(), tilted_imu(0.61), 0.0, TripCause.TILT, None),
])
def test_each_trip_names_its_cause(state, imu, imu_age, cause, joint):
    trip = SafetyLayer(ROBOT, PERIOD).assess(state, imu, imu_age)
    assert trip is not None and trip.cause is cause
    if joint is not None:
        assert trip.joints == (joint,) and joint in trip.detail


def test_just_inside_every_threshold_nothing_trips():
    config = SafetyConfig()
    safety = SafetyLayer(ROBOT, PERIOD)
    limit = ROBOT.can.command_timeout_ms / 1000 - config.timeout_margin_s
    assert safety.max_motor_age_s == pytest.approx(limit)
    state = joint_state(age_s=np.full(N, limit), command_gap_s=np.full(N, limit),
                        bad_readings=np.full(N, config.max_bad_readings),
                        temperature=np.full(N, config.max_temperature_c))
    assert safety.assess(state, tilted_imu(0.59), config.max_imu_age_s) is None


def test_late_cycles_are_no_trip_while_commands_go_out():
    safety = SafetyLayer(ROBOT, PERIOD)
    for gap in (1.5 * PERIOD, 3 * PERIOD, 3.5 * PERIOD):  # the loop late, again and again
        assert safety.assess(joint_state(command_gap_s=np.full(N, gap)), UPRIGHT, 0.0) is None


def test_no_command_before_the_first_one_is_no_trip():
    state = joint_state(command_gap_s=np.full(N, np.nan))  # the motors' watchdog has not started either
    assert SafetyLayer(ROBOT, PERIOD).assess(state, UPRIGHT, 0.0) is None


def test_a_margin_that_leaves_no_period_is_refused():
    margin = ROBOT.can.command_timeout_ms / 1000
    with pytest.raises(ValueError, match="timeout_margin_s"):
        SafetyLayer(ROBOT, PERIOD, SafetyConfig(timeout_margin_s=margin))


def test_the_measured_state_torque_estimate_trips_where_the_target_cannot_be_pulled_back(safety):
    knee = ROBOT.joint_names.index("l_knee")
    assert safety.assess(joint_state(), UPRIGHT, 0.0) is None
    safety.mit(DEFAULT, KP, KD)
    pushed = DEFAULT.copy()
    pushed[knee] += 1.2 * SafetyConfig().max_effort_ratio * safety.effort_limit[knee] / KP[knee]
    pushed[knee] = min(pushed[knee], ROBOT.joints[knee].position_limits[1])  # a reading the bus accepts
    trip = safety.assess(joint_state(position=pushed), UPRIGHT, 0.0)
    assert trip is not None and trip.cause is TripCause.EFFORT and trip.joints == ("l_knee",)
    assert abs(safety.measured_effort[knee]) > safety.effort_limit[knee]


def test_a_nan_in_the_action_trips():
    action = np.zeros(14)
    action[4] = np.inf
    trip = SafetyLayer.check_finite("action", action)
    assert trip.cause is TripCause.NON_FINITE and "action" in trip.detail
    assert SafetyLayer.check_finite("action", np.zeros(14)) is None


@pytest.mark.parametrize(("field", "value"), [("max_tilt_rad", 3.0), ("max_imu_age_s", 5.0),
                                              ("max_temperature_c", 150.0), ("max_effort_ratio", 0.5),
                                              ("max_bad_readings", 0), ("soft_margin_rad", -0.1)])
def test_a_safety_value_outside_its_safe_range_is_one_line(field, value):
    with pytest.raises(ValueError, match=rf"^safety\.{field}: expected a number in \[.*\], got {value}$"):
        SafetyConfig(**{field: value})
