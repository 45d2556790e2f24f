"""The model a fit simulates: hi.xml with the pelvis held in the air (as the mock's `hanging` start and a hung
robot), each joint's actuator the motor's PD law at robot.yaml's gains, stepped at the motors' physics rate.

The PD law is explicit, as a motor's firmware computes it from the state at the start of a step (Euler: joint
damping implicit, the actuators' velocity term not), so that a fit to the mock meets the mock's own dynamics.
"""

from __future__ import annotations

import mujoco

from hiwalk.mock.poses import HANGING_HEIGHT
from hiwalk.robot import Robot
from hiwalk.sysid.wire import wire_gains


def hanging_spec(robot: Robot, physics_dt: float) -> mujoco.MjSpec:
    """hi.xml hung by the pelvis, one PD position actuator per joint (ctrl = the target, model order) at the gains
    the motors get over the wire."""
    spec = mujoco.MjSpec.from_file(str(robot.mjcf_path))
    base = spec.body(robot.links.base)
    spec.delete(base.first_joint())
    base.pos = [0.0, 0.0, HANGING_HEIGHT]
    for key in list(spec.keys):
        spec.delete(key)
    spec.option.timestep = physics_dt
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_EULER
    # hung, the robot touches nothing; the fit reads joint states, not sensors: both cost a third of a step
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT | mujoco.mjtDisableBit.mjDSBL_SENSOR
    for joint, kp, kd in zip(robot.joints, *wire_gains(robot), strict=True):
        actuator = spec.actuator(joint.name)
        actuator.gainprm[0] = kp
        actuator.biasprm[:3] = [0.0, -kp, -kd]
        actuator.forcelimited = mujoco.mjtLimited.mjLIMITED_FALSE
        actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
    return spec


def actuator_order(model: mujoco.MjModel, robot: Robot) -> list[int]:
    """The actuator of each joint, model order (hi.xml names them after their joints)."""
    return [model.actuator(name).id for name in robot.joint_names]
