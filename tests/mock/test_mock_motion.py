"""Through the mock over the virtual bus: MIT targets are reached, the ankle mapping matters, STOP sags."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from hiwalk.hal.bus import JointCommand
from hiwalk.hal.protocol import Mode
from hiwalk.robot import load_robot

ROBOT = load_robot()

INDEX = {name: i for i, name in enumerate(ROBOT.joint_names)}


def _asymmetric_targets() -> np.ndarray:
    """The default pose with pitch and roll moved differently on each ankle (and a few other joints)."""
    q = ROBOT.array("default_position").copy()
    q[INDEX["l_ankle_pitch"]] += 0.25
    q[INDEX["l_ankle_roll"]] -= 0.2
    q[INDEX["r_ankle_pitch"]] -= 0.15
    q[INDEX["r_ankle_roll"]] += 0.3
    q[INDEX["l_hip_yaw"]] += 0.2  # a direction -1 motor
    q[INDEX["r_shoulder_pitch"]] -= 0.4
    return q


def _gravity_torques(model: mujoco.MjModel, q: np.ndarray) -> np.ndarray:
    data = mujoco.MjData(model)
    data.qpos[[model.joint(name).qposadr[0] for name in ROBOT.joint_names]] = q
    mujoco.mj_forward(model, data)
    return data.qfrc_bias[[model.joint(name).dofadr[0] for name in ROBOT.joint_names]].copy()


def test_the_default_pose_is_held_with_the_configured_gains(hanging):
    target = ROBOT.array("default_position")
    state = hanging.hold(hanging.mit(target), 2.0)
    np.testing.assert_array_less(np.abs(hanging.mock.joint_positions() - target), 0.02)
    assert all(mode is Mode.MIT for mode in state.mode)
    assert hanging.bus.stats.lost == 0 and hanging.bus.stats.late == 0


def test_asymmetric_targets_with_gravity_feedforward_are_reached(hanging):
    target = _asymmetric_targets()
    command = hanging.mit(target)
    command.torque = _gravity_torques(hanging.mock.model, target)
    hanging.hold(command, 2.0)
    np.testing.assert_array_less(np.abs(hanging.mock.joint_positions() - target), 0.005)


def test_a_host_without_the_ankle_linkage_misses_the_ankle_targets(make_rig):
    naive = dataclasses.replace(ROBOT, parallel_ankles=())
    target = _asymmetric_targets()
    with make_rig("hanging", bus_robot=naive) as rig:
        command = rig.mit(target)
        command.torque = _gravity_torques(rig.mock.model, target)
        rig.hold(command, 2.0)
        error = np.abs(rig.mock.joint_positions() - target)
    ankles = [INDEX[name] for name in ("l_ankle_pitch", "l_ankle_roll", "r_ankle_pitch", "r_ankle_roll")]
    assert error[ankles].max() > 0.1
    assert np.delete(error, ankles).max() < 0.005  # only the linkage is wrong


def test_the_robot_stands_under_mit_and_sags_under_stop(standing):
    height = standing.mock.data.qpos[2]
    standing.hold(standing.mit(ROBOT.array("default_position")), 1.0)
    assert abs(standing.mock.data.qpos[2] - height) < 0.02
    state = standing.hold(JointCommand.idle(Mode.STOP, len(ROBOT.joints)), 1.0)
    assert all(mode is Mode.STOP for mode in state.mode)
    assert standing.mock.data.qpos[2] < height - 0.1
    np.testing.assert_allclose(standing.mock.joint_torques(), 0.0, atol=1e-12)


def test_brake_damps_every_joint_against_its_motion(hanging):
    hanging.hold(hanging.mit(_asymmetric_targets()), 0.5)
    hanging.hold(hanging.mit(ROBOT.array("default_position")), 0.02)  # one period: the joints start to move
    velocity = hanging.mock.joint_velocities()
    hanging.cycle(JointCommand.idle(Mode.BRAKE, len(ROBOT.joints)))
    torque = hanging.mock.joint_torques()
    moving = np.abs(velocity) > 0.05
    assert moving.sum() >= 4
    # Braking opposes motion; the ankle joints mix two motors, so check the sign of the power only.
    assert (torque[moving] * hanging.mock.joint_velocities()[moving] <= 0).all()


def test_one_to_many_frames_drive_the_mock_the_same_way(make_rig):
    target = _asymmetric_targets()
    with make_rig("hanging", one_to_many=True) as rig:
        command = rig.mit(target)
        command.torque = _gravity_torques(rig.mock.model, target)
        state = rig.hold(command, 1.0)
        np.testing.assert_array_less(np.abs(rig.mock.joint_positions() - target), 0.005)
        cycles = round(1.0 * ROBOT.policy_rate_hz)
        per_port = [sum(j.motor.port == port for j in ROBOT.joints) for port in ROBOT.can.ports]
        assert rig.bus.stats.sent == cycles * sum(-(-n // 6) for n in per_port)  # six motors a frame
        braked = rig.cycle(JointCommand.idle(Mode.BRAKE, len(ROBOT.joints)))
    assert all(mode is Mode.MIT for mode in state.mode)
    assert all(mode is Mode.BRAKE for mode in braked.mode)
