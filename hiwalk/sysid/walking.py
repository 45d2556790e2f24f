"""A walking run as a regression: per cycle and joint, the impulse the rigid body needs (MuJoCo's inverse
dynamics along the logged motion, the base's from the IMU), where that joint's subtree touches nothing.

Over one cycle [t_k, t_k+1] a joint j obeys, integrated (no differentiated velocities: at 50 Hz a target's step
inside the cycle would smear any acceleration estimate):

    int tau_motor dt - damping (p_k+1 - p_k) - armature (v_k+1 - v_k) - frictionloss T sign(v) = R_kj + B_kj dv_k
    R_kj = [ (M_k + M_k+1) / 2 (qdot_k+1 - qdot_k) ]_j + T (bias_k + bias_k+1)_j / 2   (base's linear part 0)

with M and bias (Coriolis and gravity) those of hi.xml without armature, damping and friction, at the logged joint
state and the base's orientation and angular velocity (from the IMU's, through the waist). B_kj (the coupling of
joint j to the base's linear velocity, M's columns for it) times the base's velocity change dv_k over the cycle
is the one term the log cannot give: a 50 Hz accelerometer sample cannot be integrated across a cycle in which
every target's step jerks the base. It is eliminated per cycle instead: the fit sees each cycle's residuals
projected off the span of B_k over the cycle's free joints (`projectors`), as if dv_k were fitted too. The base's
velocity itself does not enter (a joint's torque is the same in any uniformly moving frame).

Joint j's row of inverse dynamics holds only its subtree's bodies and the base: it is exact, whatever the contact
forces elsewhere, as long as nothing touches that subtree. The waist and the arms never touch anything; a leg's
joints count in the cycles its foot is in the air at both ends, FOOT_CLEARANCE_M above the other foot (the
kinematics and the IMU's orientation give the feet's heights: no contact sensor, no gait clock needed).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from hiwalk.robot import Robot
from hiwalk.sysid.runs import WalkingLog

FOOT_CLEARANCE_M = 0.02  # a foot this much above the other is in the air (flat ground)
MIN_SPEED = 0.2  # rad/s: slower anywhere in the cycle, a joint may stick or its friction not be at its Coulomb level
TORQUE_MARGIN = 0.9  # of the torque limit: above it the motor may saturate, the PD law no longer holds
MIN_FREE_JOINTS = 6  # a cycle with fewer free joints says little once its 3 base velocity changes are fitted


@dataclass(frozen=True)
class CycleTerms:
    """Per cycle k (rows k to k + 1) and joint (model order) what the regression needs."""

    times: np.ndarray  # (k + 1,) the rows' times
    rigid_impulse: np.ndarray  # (k, n) R: the rigid body's impulse, N m s, at no base velocity change
    base_coupling: np.ndarray  # (k, n, 3) B: the impulse per m/s of the base's velocity change (world)
    free: np.ndarray  # (k, n) bool: the joint's subtree touches nothing, it slips, the PD law holds
    inertia: np.ndarray  # (k, n) M_jj, the rigid body's (mean of the two rows')
    position_change: np.ndarray  # (k, n)
    velocity_change: np.ndarray  # (k, n)
    slip_time: np.ndarray  # (k, n) T sign(v): the friction's impulse per Nm
    foot_heights: np.ndarray  # (k + 1, feet) m, relative to the base


def rigid_model(robot: Robot) -> mujoco.MjModel:
    """hi.xml floating, without the motors' armature, damping and friction (the terms fitted) or contacts."""
    spec = mujoco.MjSpec.from_file(str(robot.mjcf_path))
    for joint in robot.joints:
        element = spec.joint(joint.name)
        element.armature, element.frictionloss = 0.0, 0.0
        element.damping[0] = 0.0
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    return spec.compile()


def subtree_joints(model: mujoco.MjModel, robot: Robot, link: str) -> np.ndarray:
    """(n,) bool: robot joints whose body is `link` or an ancestor of it up to the base (a leg's joints)."""
    ancestors, body = set(), model.body(link).id
    while body > 0:
        ancestors.add(body)
        body = int(model.body_parentid[body])
    return np.array([int(model.jnt_bodyid[model.joint(j).id]) in ancestors for j in robot.joint_names])


class BaseFromImu:
    """The floating base's (the pelvis's) state from the IMU link's, through the joints between them."""

    def __init__(self, model: mujoco.MjModel, robot: Robot) -> None:
        self.model, self.data = model, mujoco.MjData(model)
        self.imu_body = model.body(robot.links.imu).id
        self.qpos = np.array([model.joint(j).qposadr[0] for j in robot.joint_names])
        self.dofs = np.array([model.joint(j).dofadr[0] for j in robot.joint_names])

    def relative(self, q: np.ndarray, qdot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """With the base at rest: the IMU link's orientation (3x3) and angular velocity (its own frame) that the
        joints give it."""
        d = self.data
        d.qpos[:], d.qvel[:] = 0.0, 0.0
        d.qpos[3] = 1.0
        d.qpos[self.qpos], d.qvel[self.dofs] = q, qdot
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_comPos(self.model, d)
        mujoco.mj_comVel(self.model, d)
        velocity = np.zeros(6)
        mujoco.mj_objectVelocity(self.model, d, mujoco.mjtObj.mjOBJ_BODY, self.imu_body, velocity, 1)
        return d.xmat[self.imu_body].reshape(3, 3).copy(), velocity[:3]


def _quat_to_matrix(quaternion: np.ndarray) -> np.ndarray:
    matrix = np.zeros(9)
    mujoco.mju_quat2Mat(matrix, quaternion / np.linalg.norm(quaternion))
    return matrix.reshape(3, 3)


def cycle_terms(model: mujoco.MjModel, robot: Robot, log: WalkingLog) -> CycleTerms:
    """The regression's terms for every cycle of a walking log (see the module's equation)."""
    base = BaseFromImu(model, robot)
    data = mujoco.MjData(model)
    rows = len(log.times)
    joint_dofs, feet = base.dofs, [model.body(f).id for f in robot.links.feet]
    mass = np.zeros((rows, model.nv, model.nv))
    bias = np.zeros((rows, model.nv))
    qdot = np.zeros((rows, model.nv))
    heights = np.zeros((rows, len(feet)))
    steps = np.diff(log.times)
    readable = _finite_rows(log)
    for k in np.flatnonzero(readable):  # a row with a reading missing is no cycle's end (the rest stays 0)
        q, v = log.positions[k], log.velocities[k]
        rel_rot, rel_omega = base.relative(q, v)
        imu_rot = _quat_to_matrix(log.quaternions[k])
        base_rot = imu_rot @ rel_rot.T
        omega = rel_rot @ (log.gyros[k] - rel_omega)  # the base's, in its own frame
        quaternion = np.zeros(4)
        mujoco.mju_mat2Quat(quaternion, base_rot.ravel())
        data.qpos[:3], data.qpos[3:7] = 0.0, quaternion
        data.qpos[base.qpos] = q
        data.qvel[:3], data.qvel[3:6] = 0.0, omega  # the base's linear velocity: B's (see the module)
        data.qvel[joint_dofs] = v
        mujoco.mj_forward(model, data)
        mujoco.mj_fullM(model, data, mass[k])
        heights[k] = data.xpos[feet, 2]
        qdot[k], bias[k] = data.qvel, data.qfrc_bias
    mean_mass = 0.5 * (mass[1:] + mass[:-1])
    impulse = np.einsum("kij,kj->ki", mean_mass, np.diff(qdot, axis=0)) + 0.5 * steps[:, None] * (bias[1:]
                                                                                                  + bias[:-1])
    p, v = log.positions, log.velocities
    free = _free(model, robot, log, heights)
    free &= (free.sum(1) >= MIN_FREE_JOINTS)[:, None]
    inertia = np.maximum(np.einsum("kii->ki", mean_mass)[:, joint_dofs], 1e-6)  # 0 where a row is missing
    return CycleTerms(log.times, impulse[:, joint_dofs], mean_mass[:, joint_dofs, :3], free, inertia,
                      np.diff(p, axis=0), np.diff(v, axis=0), steps[:, None] * np.sign(v[1:]), heights)


def _free(model: mujoco.MjModel, robot: Robot, log: WalkingLog, heights: np.ndarray) -> np.ndarray:
    """(k, n): the cycles and joints the equation holds for."""
    legs = [subtree_joints(model, robot, foot) for foot in robot.links.feet]
    touching = np.zeros((len(log.times), len(robot.joints)), dtype=bool)
    for i, leg in enumerate(legs):
        others = np.delete(heights, i, axis=1).min(axis=1)
        grounded = heights[:, i] - others < FOOT_CLEARANCE_M
        touching |= grounded[:, None] & leg[None, :]
    touching = touching[1:] | touching[:-1]
    v, tau = log.velocities, log.torques
    slipping = _keeps_moving(log.times, log.positions, v)
    limits = np.array([j.motor.model.torque_limit for j in robot.joints])
    unsaturated = (np.abs(tau[1:]) < TORQUE_MARGIN * limits) & (np.abs(tau[:-1]) < TORQUE_MARGIN * limits)
    finite = _finite_rows(log)
    return ~touching & slipping & unsaturated & (finite[1:] & finite[:-1])[:, None]


def _finite_rows(log: WalkingLog) -> np.ndarray:
    """(k + 1,) rows whose every reading and target is there (a lost reply or IMU sample is logged as nan)."""
    finite = np.isfinite(np.concatenate([log.targets, log.positions, log.velocities, log.torques], 1)).all(1)
    return finite & np.isfinite(np.concatenate([log.quaternions, log.gyros], 1)).all(1)


def _keeps_moving(times: np.ndarray, p: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(k, n): the joint moves one way at MIN_SPEED or more through the whole cycle, as far as the cubic through
    both rows' positions and velocities shows (a light joint can reverse between two rows of the same sign)."""
    steps = np.diff(times)[:, None]
    # the cubic's velocity at fractions s of the cycle: a quadratic in s
    slope = (p[1:] - p[:-1]) / steps
    fractions = np.linspace(0.0, 1.0, 9)[:, None, None]
    velocity = ((6 * fractions - 6 * fractions**2) * slope + (3 * fractions**2 - 4 * fractions + 1) * v[:-1]
                + (3 * fractions**2 - 2 * fractions) * v[1:])
    return (velocity.min(0) >= MIN_SPEED) | (velocity.max(0) <= -MIN_SPEED)


def projectors(terms: CycleTerms) -> np.ndarray:
    """(k, n, n) per cycle the projection off the span of its free joints' base coupling (zero elsewhere): a
    residual projected by it is the one left after the best base velocity change of that cycle."""
    k, n = terms.free.shape
    out = np.zeros((k, n, n))
    for c in np.flatnonzero(terms.free.any(1)):
        rows = np.flatnonzero(terms.free[c])
        coupling = terms.base_coupling[c, rows]
        basis, singular, _ = np.linalg.svd(coupling, full_matrices=False)
        basis = basis[:, singular > 1e-9 * max(singular.max(), 1e-12)]
        out[c][np.ix_(rows, rows)] = np.eye(len(rows)) - basis @ basis.T
    return out
