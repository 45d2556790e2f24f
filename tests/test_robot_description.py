"""The Hi description: both model files agree with robot.yaml and with each other, and the robot stands."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from hiwalk.description import main as generate_main
from hiwalk.robot import DEFAULT_ROBOT_DIR, load_robot
from hiwalk.standing import stand

REFERENCE_MASS_KG = 15.4


@pytest.fixture(scope="module")
def robot():
    return load_robot()


@pytest.fixture(scope="module")
def mj_model(robot):
    return mujoco.MjModel.from_xml_path(str(robot.mjcf_path))


@pytest.fixture(scope="module")
def pin_model(robot):
    return pin.buildModelFromUrdf(str(robot.urdf_path), pin.JointModelFreeFlyer())


def test_generated_files_are_up_to_date():
    assert generate_main([str(DEFAULT_ROBOT_DIR), "--check"]) == 0


def test_fourteen_policy_joints_in_action_order(robot):
    names = robot.policy_joint_names
    sides = [
        f"{s}_{j}"
        for s in "lr"
        for j in ("hip_pitch", "hip_roll", "hip_yaw", "knee", "ankle_pitch", "ankle_roll")
    ]
    assert names == (*sides, "l_shoulder_pitch", "r_shoulder_pitch")
    assert len(robot.joints) == 23


def test_both_models_have_the_yaml_joints_axes_and_limits(robot, mj_model, pin_model):
    for joint in robot.policy_joints:
        mj_joint = mj_model.joint(joint.name)
        np.testing.assert_allclose(mj_joint.axis, joint.axis)
        np.testing.assert_allclose(mj_joint.range, joint.position_limits)
        jid = pin_model.getJointId(joint.name)
        assert jid < pin_model.njoints, joint.name
        q, v = pin_model.idx_qs[jid], pin_model.idx_vs[jid]
        assert (pin_model.lowerPositionLimit[q], pin_model.upperPositionLimit[q]) == pytest.approx(
            joint.position_limits
        )
        assert pin_model.effortLimit[v] == pytest.approx(joint.effort_limit)
        assert pin_model.velocityLimit[v] == pytest.approx(joint.velocity_limit)
        # The joint's own column of its local-frame Jacobian is a pure rotation about its axis.
        jacobian = pin.computeJointJacobian(pin_model, pin_model.createData(), pin.neutral(pin_model), jid)
        np.testing.assert_allclose(jacobian[3:, v], joint.axis, atol=1e-9)
        np.testing.assert_allclose(jacobian[:3, v], 0, atol=1e-9)


def test_total_mass(mj_model, pin_model):
    mj_mass = float(np.sum(mj_model.body_mass))
    pin_mass = float(sum(inertia.mass for inertia in pin_model.inertias))
    assert mj_mass == pytest.approx(pin_mass, rel=0.01)
    assert mj_mass == pytest.approx(REFERENCE_MASS_KG, rel=0.05)


def _mujoco_points(mj_model, robot, joint_positions, sites):
    data = mujoco.MjData(mj_model)
    data.qpos[:7] = [0, 0, 0, 1, 0, 0, 0]
    data.qpos[7:] = joint_positions
    mujoco.mj_kinematics(mj_model, data)
    return np.array([data.site(site).xpos for site in sites])


def _pinocchio_points(pin_model, joint_positions, sites):
    data = pin_model.createData()
    q = np.concatenate([[0, 0, 0, 0, 0, 0, 1], joint_positions])
    pin.framesForwardKinematics(pin_model, data, q)
    return np.array([data.oMf[pin_model.getFrameId(site)].translation for site in sites])


def test_forward_kinematics_agree_within_a_millimetre(robot, mj_model, pin_model):
    sites = ["l_foot_site", "r_foot_site", "l_hand_site", "r_hand_site", "imu"]
    lower, upper = robot.array("position_limits").T
    rng = np.random.default_rng(0)
    poses = [robot.array("default_position")] + [rng.uniform(lower, upper) for _ in range(20)]
    for pose in poses:
        mj_points = _mujoco_points(mj_model, robot, pose, sites)
        pin_points = _pinocchio_points(pin_model, pose, sites)
        np.testing.assert_allclose(mj_points, pin_points, atol=1e-3)
    # A random pose moves the feet: the comparison is not trivially of two constant points.
    assert np.ptp([_mujoco_points(mj_model, robot, p, sites[:1])[0, 0] for p in poses]) > 0.05


def test_stands_ten_seconds_under_pd(robot):
    report = stand(robot, seconds=10.0)
    assert abs(report.height_drift) < 0.02
    assert report.min_limit_margin_rad > 0
    assert report.max_tilt_rad < np.radians(15)
    assert report.solver_warnings == {}
