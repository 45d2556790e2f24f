"""A joint-space command for every motor, and the CAN frames that carry it: through the transmission to motor
space, one frame a motor or one-to-many frames a port, in the firmware table's codes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hiwalk.hal.protocol import (
    DataType,
    FirmwareTable,
    ManyAction,
    Mode,
    MotorCommand,
    ProtocolError,
    Query,
    encode_command,
    encode_enable_many,
    encode_mit_many,
)
from hiwalk.hal.transmission import Transmission
from hiwalk.robot import Robot

COMMAND_MODES = (Mode.STOP, Mode.BRAKE, Mode.MIT)  # what the bus sends; telemetry records a mode by its index
_ENABLE_ACTIONS = {Mode.STOP: ManyAction.STOP, Mode.BRAKE: ManyAction.BRAKE}


@dataclass
class JointCommand:
    """One command for every motor, in joint space and model order; BRAKE and STOP ignore the arrays."""

    mode: Mode
    position: np.ndarray
    velocity: np.ndarray
    torque: np.ndarray
    kp: np.ndarray
    kd: np.ndarray

    @classmethod
    def idle(cls, mode: Mode, n: int) -> JointCommand:
        """A BRAKE or STOP command for n motors."""
        return cls(mode, *(np.zeros(n) for _ in range(5)))


class CommandFrames:
    """The frames of a JointCommand on this robot's ports."""

    def __init__(self, robot: Robot, transmission: Transmission, table: FirmwareTable, dtype: DataType, *,
                 one_to_many: bool) -> None:
        self.transmission, self.table, self.dtype, self.one_to_many = transmission, table, dtype, one_to_many
        ports = [j.motor.port for j in robot.joints]
        self._ids = [j.motor.id for j in robot.joints]
        self._on_port = {port: [i for i, p in enumerate(ports) if p == port] for port in robot.can.ports}

    def encode(self, command: JointCommand, query: Query) -> list[tuple[str, int, bytes]]:
        """(port, arbitration id, payload) of every frame that carries `command`, each asking back `query`."""
        if command.mode not in COMMAND_MODES:
            raise ValueError(f"JointCommand.mode must be MIT, BRAKE or STOP, got {command.mode!r}")
        frames: list[tuple[str, int, bytes]] = []
        table, dtype = self.table, self.dtype
        if command.mode is not Mode.MIT:
            for port, indices in self._on_port.items():
                ids = [self._ids[i] for i in indices]
                if self.one_to_many:
                    action = _ENABLE_ACTIONS[command.mode]
                    frames.append((port, *encode_enable_many(action, ids, table=table, query=query)))
                else:
                    idle = MotorCommand(command.mode)
                    frames += [(port, *encode_command(motor_id, idle, table=table, dtype=dtype, query=query))
                               for motor_id in ids]
            return frames
        n = len(self._ids)
        arrays = [np.asarray(getattr(command, name), dtype=float)
                  for name in ("position", "velocity", "torque", "kp", "kd")]
        for name, values in zip(("position", "velocity", "torque", "kp", "kd"), arrays, strict=True):
            if values.shape != (n,) or not np.isfinite(values).all():
                raise ValueError(f"JointCommand.{name}: expected {n} finite values in model order, "
                                 f"got {values}")
        t = self.transmission
        kp, kd = t.joint_to_motor_gains(arrays[3], arrays[4])
        motor = np.stack([t.joint_to_motor_position(arrays[0]), t.joint_to_motor_velocity(arrays[1]),
                          t.joint_to_motor_torque(arrays[2]), kp, kd], axis=1).tolist()
        try:
            for port, indices in self._on_port.items():
                commands = {self._ids[i]: MotorCommand(Mode.MIT, *motor[i]) for i in indices}
                if self.one_to_many:
                    many = encode_mit_many(commands, table=table, query=query)
                    frames += [(port, *frame) for frame in many]
                else:
                    frames += [(port, *encode_command(motor_id, mit, table=table, dtype=dtype, query=query))
                               for motor_id, mit in commands.items()]
        except ProtocolError as error:
            raise ValueError(f"JointCommand does not encode: {error}") from None
        return frames
