"""The mock motors' side of the CAN protocol: each host frame decoded, its commands handed to the firmware, and
the answers the firmware gives (state replies, versions, acknowledgements, periodic replies) queued on the wire."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace

import can
import numpy as np

from hiwalk.hal.imu_frames import IMU_FRAME_ID
from hiwalk.hal.protocol import (
    BROADCAST_ID,
    CLASSIC_MIT_REPLY_QUERY,
    ChangeId,
    CommandTimeout,
    DataType,
    FirmwareTable,
    FrameKind,
    ManyAction,
    Mode,
    MotorCommand,
    PeriodicReply,
    ProtocolError,
    Query,
    Reboot,
    SaveSettings,
    SetZero,
    StateRequest,
    SystemCommand,
    VersionItem,
    VersionQuery,
    decode_classic_mit,
    decode_command,
    decode_enable_many,
    decode_mit_many,
    decode_system_command,
    encode_acknowledgement,
    encode_model_reply,
    encode_older_version_answer,
    encode_reply,
    encode_version_reply,
    frame_kind,
    older_version_query_target,
    parse_id,
)
from hiwalk.mock.actuators import DelayLine
from hiwalk.mock.faults import MockFaults, MockStats
from hiwalk.mock.firmware import FirmwareIdentity, MotorFirmware
from hiwalk.mock.wire import TIME_EPS, MockWire
from hiwalk.robot import Robot


class MotorResponder:
    """Every motor's CAN side, by joint index; `encoder` and `motor_velocity` (motor space) are the shafts'
    state this physics step, which replies report and zeroing takes."""

    def __init__(self, robot: Robot, table: FirmwareTable, identities: Mapping[str, FirmwareIdentity],
                 firmware: MotorFirmware, in_transit: DelayLine, wire: MockWire, faults: MockFaults,
                 stats: MockStats) -> None:
        self.robot, self.table, self.firmware, self._in_transit = robot, table, firmware, in_transit
        self._wire, self._faults, self._stats = wire, faults, stats
        joints = len(robot.joints)
        self.motor_ids = [j.motor.id for j in robot.joints]
        self.ports = [j.motor.port for j in robot.joints]
        self._index = {(j.motor.port, j.motor.id): i for i, j in enumerate(robot.joints)}
        self.identities = self._identities(identities)
        self._older = np.array([identity.older_protocol for identity in self.identities])
        self.silent = np.zeros(joints, dtype=bool)  # neither hears nor answers (MockFaults.silent_motors)
        self._period_s = np.zeros(joints)
        self._period_query: list[Query] = [Query.STATE] * joints
        self._next_periodic_s = np.zeros(joints)
        self.encoder = np.zeros(joints)
        self.motor_velocity = np.zeros(joints)

    def _identities(self, given: Mapping[str, FirmwareIdentity]) -> list[FirmwareIdentity]:
        unknown = sorted(set(given) - set(self.robot.joint_names))
        if unknown:
            raise ValueError(f"MockRobot identities: unknown joint {unknown[0]!r} (robot.yaml lists "
                             f"{', '.join(self.robot.joint_names)})")
        return [given.get(j.name, FirmwareIdentity(self.table.min_version, j.motor.model.name))
                for j in self.robot.joints]

    def _targets(self, port: str, motor_id: int) -> list[int]:
        """The motors a frame of this table addresses; motors on the older protocol hear none of them."""
        if motor_id == BROADCAST_ID:
            return [i for i, p in enumerate(self.ports) if p == port and not self.silent[i] | self._older[i]]
        i = self._index.get((port, motor_id))
        return [] if i is None or self.silent[i] or self._older[i] else [i]

    def on_frame(self, port: str, message: can.Message, now: float) -> None:
        self._stats.frames_in += 1
        if message.is_error_frame or message.arbitration_id == IMU_FRAME_ID:
            return
        arbitration_id, data = message.arbitration_id, bytes(message.data)
        older_target = older_version_query_target(arbitration_id, data)
        if older_target is not None:
            self._answer_older_query(port, older_target, now)
            return
        try:
            kind = frame_kind(arbitration_id, data)
            if kind is FrameKind.MOTOR_COMMAND:
                motor_id, command, query = decode_command(arbitration_id, data, table=self.table)
                reply_type = parse_id(arbitration_id).dtype
                for i in self._targets(port, motor_id):
                    self._command(i, command, now, query, reply_type)
            elif kind is FrameKind.CLASSIC_MIT:
                motor_id, command = decode_classic_mit(arbitration_id, data, table=self.table)
                for i in self._targets(port, motor_id):
                    self._command(i, command, now, CLASSIC_MIT_REPLY_QUERY, DataType.INT16)
            elif kind is FrameKind.MIT_MANY:
                commands, query = decode_mit_many(arbitration_id, data, table=self.table)
                for motor_id, command in commands.items():
                    for i in self._targets(port, motor_id):
                        self._command(i, command, now, query, DataType.INT16)
            elif kind is FrameKind.ENABLE_MANY:
                action, motor_ids, query = decode_enable_many(arbitration_id, data, table=self.table)
                for motor_id in motor_ids:
                    for i in self._targets(port, motor_id):
                        self._enable(i, action, now)
                        self._reply(i, query, DataType.INT16, now)
            elif kind is FrameKind.SYSTEM_COMMAND:
                motor_id, system = decode_system_command(arbitration_id, data, table=self.table)
                reply_type = parse_id(arbitration_id).dtype
                for i in self._targets(port, motor_id):
                    self._system(i, system, now, reply_type)
        except ProtocolError:
            self._stats.bad_frames += 1

    def _command(self, i: int, command: MotorCommand, now: float, query: Query, reply_type: DataType) -> None:
        if self._in_transit.delays(i):  # the motor model's transport delay: it acts later, it answers now
            self._in_transit.push(i, command, now)
        elif not self.firmware.command(i, command, now):
            self._stats.refused += 1
        self._reply(i, query, reply_type, now)

    def _enable(self, i: int, action: ManyAction, now: float) -> None:
        if action is ManyAction.STOP or action is ManyAction.BRAKE:
            mode = Mode.STOP if action is ManyAction.STOP else Mode.BRAKE
            self.firmware.command(i, MotorCommand(mode), now)
        elif action is ManyAction.REBOOT:
            self.firmware.reboot(i)
        else:
            self.firmware.set_zero(i, self.encoder[i])

    def _answer_older_query(self, port: str, motor_id: int, now: float) -> None:
        i = self._index.get((port, motor_id))
        identity = None if i is None or self.silent[i] else self.identities[i]
        if identity is not None and identity.older_protocol and identity.firmware is not None:
            self._wire.queue(port, *encode_older_version_answer(motor_id, identity.firmware), now)

    def _identify(self, i: int, item: VersionItem, now: float) -> None:
        identity, motor_id = self.identities[i], self.motor_ids[i]
        if item is VersionItem.MODEL:
            if identity.model is not None:
                frame = encode_model_reply(motor_id, identity.model, nibbles=identity.model_nibbles)
                self._wire.queue(self.ports[i], *frame, now)
            return
        version = identity.firmware if item is VersionItem.FIRMWARE else identity.hardware
        if version is not None:
            self._wire.queue(self.ports[i], *encode_version_reply(motor_id, item, version,
                                                                  identity.version_layout), now)

    def _system(self, i: int, command: SystemCommand, now: float, reply_type: DataType) -> None:
        if isinstance(command, StateRequest):
            self._reply(i, command.query, reply_type, now)
        elif isinstance(command, VersionQuery):
            self._identify(i, command.item, now)
        elif isinstance(command, CommandTimeout):
            self.firmware.set_timeout(i, command.timeout_ms / 1000.0)
        elif isinstance(command, PeriodicReply):
            self._period_s[i] = command.period_us * 1e-6
            self._period_query[i] = command.query
            self._next_periodic_s[i] = now
        elif isinstance(command, SetZero):
            self.firmware.set_zero(i, self.encoder[i])
        elif isinstance(command, Reboot):
            self.firmware.reboot(i)
        elif isinstance(command, ChangeId):
            port = self.ports[i]
            del self._index[port, self.motor_ids[i]]
            self.motor_ids[i] = command.new_id
            self._index[port, command.new_id] = i
        # SaveSettings: the mock keeps its settings for its lifetime anyway.
        if self.identities[i].acknowledges and isinstance(command, (PeriodicReply, SaveSettings, SetZero, Reboot,
                                                                     ChangeId)):
            self._wire.queue(self.ports[i], *encode_acknowledgement(self.motor_ids[i]), now)

    def _reply(self, i: int, query: Query, reply_type: DataType, now: float) -> None:
        state = self.firmware.state(i, self.motor_ids[i], self.encoder[i], self.motor_velocity[i])
        glitch = self._faults.glitch.get(self.robot.joint_names[i])
        if glitch is not None:
            state = replace(state, position=glitch[0], velocity=glitch[1])
        dtype = DataType.INT16 if reply_type is DataType.ONE_TO_MANY_INT16 else reply_type
        try:
            frame = encode_reply(state, table=self.table, query=query, dtype=dtype)
        except ProtocolError:
            self._stats.encode_errors += 1
            return
        self._wire.queue(self.ports[i], *frame, now)

    def send_periodic(self, now: float) -> None:
        """The periodic replies (PeriodicReply) due this step."""
        if not self._period_s.any():  # no motor sends periodic replies: skip the vector test
            return
        due = (self._period_s > 0) & (now + TIME_EPS >= self._next_periodic_s) & ~self.silent
        for i in np.flatnonzero(due):
            self._reply(int(i), self._period_query[i], DataType.INT16, now)
            self._next_periodic_s[i] = now + self._period_s[i]  # at most one per step: periods < dt round up
