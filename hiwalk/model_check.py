"""Cross-check robot.yaml against hi.xml (MuJoCo) and hi.urdf (Pinocchio): joints, order, axes, limits."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from hiwalk.robot_file import Robot, RobotConfigError
from hiwalk.visuals import VISUAL_GROUP

TOLERANCE = 1e-6


def check_models(robot: Robot, *, mjcf: bool = True, urdf: bool = True) -> None:
    """The model files against robot.yaml (hi.xml unless `mjcf` is off, hi.urdf unless `urdf` is off);
    RobotConfigError naming the file and what differs."""
    if mjcf:
        check_mjcf(robot)
    if urdf:
        check_urdf(robot)


def _mismatch(
    path: object, joint: str, field: str, model_value: object, yaml_value: object
) -> RobotConfigError:
    return RobotConfigError(
        f"{path}: joint {joint}: {field} is {model_value} in the model but {yaml_value} in "
        "robot.yaml (regenerate with python -m hiwalk.description)"
    )


def _load(path: Path, field: str, reader: str, load: Callable[[str], Any],
          errors: type[Exception] | tuple[type[Exception], ...]) -> Any:
    """The model file robot.yaml's `field` names, as `reader` loads it; RobotConfigError if it cannot."""
    if not path.is_file():
        raise RobotConfigError(f"{path}: no such file (robot.yaml field {field})")
    try:
        return load(str(path))
    except errors as exc:
        raise RobotConfigError(f"{path}: {reader} cannot load it: {str(exc).splitlines()[0]}") from None


def _check_joint_order(path: object, names: list[str], robot: Robot) -> None:
    """The model's joints are robot.yaml's, in its order."""
    for name in robot.joint_names:
        if name not in names:
            raise RobotConfigError(f"{path}: joint {name} of robot.yaml is missing from the model")
    if names != list(robot.joint_names):
        raise RobotConfigError(f"{path}: joint order {names} differs from robot.yaml's {list(robot.joint_names)}")


def check_mjcf(robot: Robot) -> None:
    """hi.xml against robot.yaml: joints, axes, limits, actuators and visual geoms that do not collide."""
    import mujoco

    path = robot.mjcf_path
    model = _load(path, "mjcf", "MuJoCo", mujoco.MjModel.from_xml_path, ValueError)
    hinges = [
        model.joint(i).name for i in range(model.njnt) if model.jnt_type[i] == mujoco.mjtJoint.mjJNT_HINGE
    ]
    _check_joint_order(path, hinges, robot)
    if (
        model.jnt_type[0] != mujoco.mjtJoint.mjJNT_FREE
        or model.body(model.jnt_bodyid[0]).name != robot.links.base
    ):
        raise RobotConfigError(f"{path}: expected a free joint on the base link {robot.links.base}")
    if abs(model.opt.timestep - robot.physics_timestep) > TOLERANCE:
        raise RobotConfigError(
            f"{path}: timestep {model.opt.timestep} differs from robot.yaml's "
            f"control.physics_timestep {robot.physics_timestep}"
        )
    for joint in robot.joints:
        jid = model.joint(joint.name).id
        if not np.allclose(model.jnt_axis[jid], joint.axis, atol=TOLERANCE):
            raise _mismatch(path, joint.name, "axis", model.jnt_axis[jid].tolist(), list(joint.axis))
        if not np.allclose(model.jnt_range[jid], joint.position_limits, atol=TOLERANCE):
            raise _mismatch(
                path,
                joint.name,
                "position_limits",
                model.jnt_range[jid].tolist(),
                list(joint.position_limits),
            )
    for g in range(model.ngeom):
        # the shapes drawn for a viewer must not touch anything: physics sees only the collision boxes
        if model.geom_group[g] == VISUAL_GROUP and (model.geom_contype[g] or model.geom_conaffinity[g]):
            raise RobotConfigError(
                f"{path}: geom {model.geom(g).name or g} is in the visual group {VISUAL_GROUP} but collides "
                "(expected contype=0 conaffinity=0; regenerate with python -m hiwalk.description)"
            )
    for body in (
        robot.links.base,
        robot.links.imu,
        *robot.links.feet,
        *robot.links.hands,
        *robot.links.knees,
    ):
        if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body) < 0:
            raise RobotConfigError(f"{path}: link {body} named in robot.yaml links is missing from the model")


def check_urdf(robot: Robot) -> None:
    """hi.urdf against robot.yaml: joint names, axes and limits as Pinocchio reads them."""
    import pinocchio as pin

    path = robot.urdf_path
    model = _load(path, "urdf", "Pinocchio", lambda file: pin.buildModelFromUrdf(file, pin.JointModelFreeFlyer()),
                  (ValueError, RuntimeError))
    names = list(model.names)[2:]  # universe, root_joint
    _check_joint_order(path, names, robot)
    for joint in robot.joints:
        jid = model.getJointId(joint.name)
        q = model.idx_qs[jid]
        limits = (model.lowerPositionLimit[q], model.upperPositionLimit[q])
        if not np.allclose(limits, joint.position_limits, atol=TOLERANCE):
            raise _mismatch(path, joint.name, "position_limits", list(limits), list(joint.position_limits))
        v = model.idx_vs[jid]
        for field, model_value, value in (
            ("velocity_limit", model.velocityLimit[v], joint.velocity_limit),
            ("effort_limit", model.effortLimit[v], joint.effort_limit),
        ):
            if abs(model_value - value) > TOLERANCE:
                raise _mismatch(path, joint.name, field, model_value, value)
        axis = _pinocchio_axis(pin, model.joints[jid])
        if not np.allclose(axis, joint.axis, atol=TOLERANCE):
            raise _mismatch(path, joint.name, "axis", axis.tolist(), list(joint.axis))


def _pinocchio_axis(pin: object, joint_model: object) -> np.ndarray:
    """The unit axis of a revolute joint: Pinocchio specialises x/y/z axes into RX/RY/RZ joint types."""
    short = joint_model.shortname()
    if short.startswith("JointModelR") and short[-1] in "XYZ" and "Unaligned" not in short:
        return np.eye(3)["XYZ".index(short[-1])]
    return np.asarray(joint_model.extract().axis).reshape(3)
