"""The bus reads back the simulation within the wire resolution; the IMU frames carry the MuJoCo sensors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hiwalk.hal.protocol import Query
from hiwalk.robot import load_robot

ROBOT = load_robot()

# int16 wire steps (docs: position 1e-4 rev, velocity 2.5e-4 rev/s, torque 0.01 Nm); a value is off by at
# most half a step per motor and an ankle joint mixes two motors with weights 1/2 (position) or 1 (torque).
POSITION_STEP = 2 * math.pi * 1e-4
VELOCITY_STEP = 2 * math.pi / 4000
TORQUE_STEP = 0.01


def _swing(t: float) -> np.ndarray:
    q = ROBOT.array("default_position").copy()
    q += 0.3 * np.sin(2 * math.pi * 1.5 * t + np.arange(len(q)))
    return np.clip(q, *np.array([j.position_limits for j in ROBOT.joints]).T)


def test_replies_match_the_simulation_within_the_wire_resolution(hanging):
    worst = np.zeros(3)
    for k in range(40):
        # A reply carries the state at the start of the physics step that handled the command, and the torque
        # the motors applied during the step before.
        position, velocity = hanging.mock.joint_positions(), hanging.mock.joint_velocities()
        torque = hanging.mock.joint_torques()
        state = hanging.cycle(hanging.mit(_swing(k * 0.02)))
        if k == 0:
            continue
        errors = [state.position - position, state.velocity - velocity, state.torque - torque]
        worst = np.maximum(worst, [np.abs(error).max() for error in errors])
        assert (state.age_s < hanging.mock.physics_dt + 1e-9).all()
    assert worst[0] <= POSITION_STEP / 2 + 1e-9
    assert worst[1] <= VELOCITY_STEP / 2 + 1e-9
    assert worst[2] <= TORQUE_STEP + 1e-9
    assert np.abs(hanging.mock.joint_velocities()).max() > 1.0  # the joints really moved


def test_temperature_comes_with_the_state_temp_query(hanging):
    assert hanging.bus.query is Query.STATE_TEMP
    state = hanging.read()
    np.testing.assert_allclose(state.temperature, hanging.mock.firmware.temperature, atol=0.05)


def test_imu_frames_carry_the_mujoco_imu_sensors(standing):
    standing.hold(standing.mit(ROBOT.array("default_position")), 0.2)
    standing.bus.receive(0)  # the frames of the period's tail
    sample = standing.imu.latest()
    assert sample is not None
    data, model = standing.mock.data, standing.mock.model
    quat = model.sensor("imu_quat")
    np.testing.assert_allclose(sample.quaternion, data.sensordata[quat.adr[0]:quat.adr[0] + 4], atol=1e-3)
    # Standing still: the accelerometer feels gravity, the gyro almost nothing.
    assert np.linalg.norm(sample.accel) == pytest.approx(9.81, abs=0.3)
    assert np.linalg.norm(sample.gyro) < 0.2
    assert sample.timestamp_us == pytest.approx(standing.mock.sim_time * 1e6, abs=2100)
    assert standing.imu.samples == standing.mock.stats.imu_frames > 0
    assert standing.imu.missed == 0
