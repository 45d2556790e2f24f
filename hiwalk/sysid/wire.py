"""The gains the motors really get: robot.yaml's, mapped to motor space as the bus maps them and through the
protocol's MIT encoding and back (12 bits each: kd 0.1 Nm s/rad arrives as 0.0955), in joint space again.

A fit that simulates robot.yaml's gains would put the wire's rounding, different for every joint, into the gain
and damping it identifies."""

from __future__ import annotations

import numpy as np

from hiwalk.hal.protocol import Mode, MotorCommand, decode_command, encode_command, firmware_table
from hiwalk.hal.transmission import Transmission
from hiwalk.robot import Robot


def wire_gains(robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    """(kp, kd) per joint (model order): the joint stiffness and damping the encoded motor gains make."""
    transmission, table = Transmission(robot), firmware_table(robot.can.firmware)
    kp_motor, kd_motor = transmission.joint_to_motor_gains(robot.array("kp"), robot.array("kd"))
    sent = [decode_command(*encode_command(1, MotorCommand(Mode.MIT, kp=float(kp), kd=float(kd)), table=table),
                           table=table)[1] for kp, kd in zip(kp_motor, kd_motor, strict=True)]
    to_motor = transmission.joint_to_motor_matrix
    # joint-space gain matrix J^T diag(k) J (m = J q); its diagonal (an ankle pair's off-diagonal is zero when
    # pitch and roll ask for the same gain, which robot.py enforces)
    kp = np.einsum("mi,m,mi->i", to_motor, np.array([c.kp for c in sent]), to_motor)
    kd = np.einsum("mi,m,mi->i", to_motor, np.array([c.kd for c in sent]), to_motor)
    return kp, kd


def wire_targets(robot: Robot, targets: np.ndarray) -> np.ndarray:
    """(k, n) joint targets as the motors decode them: the bus's motor-space positions through the protocol's
    MIT encoding (1e-4 rev a count in int16) and back to joint space."""
    transmission, table = Transmission(robot), firmware_table(robot.can.firmware)
    motor = transmission.joint_to_motor_position(targets)
    decoded = np.array([[decode_command(*encode_command(1, MotorCommand(Mode.MIT, position=float(m)), table=table),
                                        table=table)[1].position for m in row] for row in motor])
    return transmission.motor_to_joint_position(decoded)
