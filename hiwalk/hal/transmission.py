"""Joint space <-> motor space: direction signs, zero offsets and the parallel ankle linkage.

Motor i drives joint i (model order). A parallel ankle's pitch joint owns motor a and its roll joint motor b;
the linkage is linear, q_pitch = (u_a + u_b) / 2 and q_roll = (u_a - u_b) / 2, where
u = direction * (m - zero_offset) is a motor's shaft angle with its sign and offset taken out. In matrix
form q = J (m - o) with J constant, so velocities map with J as well and torques with its transpose
(power balance: tau_m = J^T tau_q).
"""

from __future__ import annotations

import numpy as np

from hiwalk.robot import Robot


class Transmission:
    """Every mapping accepts a (n,) array or a batch (..., n), n = number of joints (== number of motors)."""

    def __init__(self, robot: Robot) -> None:
        n = len(robot.joints)
        index = {name: i for i, name in enumerate(robot.joint_names)}
        linkage = np.eye(n)
        for ankle in robot.parallel_ankles:
            a, b = index[ankle.pitch], index[ankle.roll]
            linkage[np.ix_([a, b], [a, b])] = [[0.5, 0.5], [0.5, -0.5]]
        direction = np.array([j.motor.direction for j in robot.joints], dtype=float)
        self.motor_to_joint_matrix = linkage * direction  # J: columns scaled by each motor's sign
        self.joint_to_motor_matrix = np.linalg.inv(self.motor_to_joint_matrix)
        self.zero_offset = np.array([j.motor.zero_offset for j in robot.joints])
        # Diagonal of J^T diag(k) J: the motor gains whose joint stiffness is diag(k); exact for an ankle pair
        # when pitch and roll ask for the same gain, which robot.py enforces.
        self._gain_map = self.motor_to_joint_matrix**2

    def joint_to_motor_position(self, q: np.ndarray) -> np.ndarray:
        return np.asarray(q) @ self.joint_to_motor_matrix.T + self.zero_offset

    def motor_to_joint_position(self, m: np.ndarray) -> np.ndarray:
        return (np.asarray(m) - self.zero_offset) @ self.motor_to_joint_matrix.T

    def joint_to_motor_velocity(self, qdot: np.ndarray) -> np.ndarray:
        return np.asarray(qdot) @ self.joint_to_motor_matrix.T

    def motor_to_joint_velocity(self, mdot: np.ndarray) -> np.ndarray:
        return np.asarray(mdot) @ self.motor_to_joint_matrix.T

    def joint_to_motor_torque(self, tau_q: np.ndarray) -> np.ndarray:
        return np.asarray(tau_q) @ self.motor_to_joint_matrix

    def motor_to_joint_torque(self, tau_m: np.ndarray) -> np.ndarray:
        return np.asarray(tau_m) @ self.joint_to_motor_matrix

    def joint_to_motor_gains(self, kp: np.ndarray, kd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(kp) @ self._gain_map, np.asarray(kd) @ self._gain_map

    def motor_torque_limits_in_joint_space(self, motor_limits: np.ndarray) -> np.ndarray:
        """The most torque each joint gets when every motor gives up to its limit (an ankle: the sum)."""
        return np.abs(self.joint_to_motor_matrix.T) @ np.asarray(motor_limits)
