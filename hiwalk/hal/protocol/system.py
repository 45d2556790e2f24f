"""The system frames: everything but motion commands that the host asks of a motor, and the motors' answers.

They are state requests, identification queries, reboot, save, set zero, change id, command timeout and
periodic replies, and the motors' identification replies and acknowledgements. Host side: `encode_system_command`
and the `decode_*_reply` / `decode_acknowledgement` readers; motor side (the mock): `decode_system_command` and
the `encode_*_reply` / `encode_acknowledgement` writers."""

from __future__ import annotations

import enum
import struct
from dataclasses import dataclass

from hiwalk.hal.protocol.tables import (
    _QUERY_ONLY,
    _SYSTEM,
    _TIMEOUT,
    _VERSION_ITEM_CODES,
    COMMAND_TIMEOUT_MS,
    DataType,
    FirmwareTable,
    ProtocolError,
    Query,
    Version,
    VersionItem,
)
from hiwalk.hal.protocol.wire import (
    BROADCAST_ID,
    _byte,
    _check_length,
    _check_motor_id,
    _pad,
    _reply_frame,
    _single_command_id,
    reply_id,
    send_id,
)

# ---------------------------------------------------------------------------------------------------------
# System commands (int16 ids; a state request may use any data type: the reply uses the same one)

@dataclass(frozen=True)
class StateRequest:
    """``00 <query>``: the motor answers with a state reply of that query's layout."""

    query: Query


@dataclass(frozen=True)
class VersionQuery:
    """``00 04|05|07``: the firmware version, the hardware version or the model."""

    item: VersionItem


@dataclass(frozen=True)
class Reboot:
    """``03 03 01``."""


@dataclass(frozen=True)
class SaveSettings:
    """``03 03 02``: the settings survive a power cycle."""


@dataclass(frozen=True)
class SetZero:
    """The present position becomes zero."""


@dataclass(frozen=True)
class ChangeId:
    """``03 03 04 <id>``: the motor answers to ``new_id`` from now on."""

    new_id: int


@dataclass(frozen=True)
class CommandTimeout:
    """The motor brakes when no command arrives for ``timeout_ms``."""

    timeout_ms: int


@dataclass(frozen=True)
class PeriodicReply:
    """The motor sends ``query`` replies every ``period_us`` (>= 100) unasked; 0 turns them off."""

    query: Query
    period_us: int


SystemCommand = (StateRequest | VersionQuery | Reboot | SaveSettings | SetZero | ChangeId | CommandTimeout
                 | PeriodicReply)

_TIMEOUT_REGISTER = 0x1F  # second byte of the documented 05 1F F4 01 frame
_SYSTEM_OPERATIONS = {Reboot: 0x01, SaveSettings: 0x02, SetZero: 0x03, ChangeId: 0x04}
_OPERATION_BY_CODE = {code: kind for kind, code in _SYSTEM_OPERATIONS.items()}
_SYSTEM_CONFIG = 0x03  # 03 03 <operation>
_PERIODIC_SELECT = (0x00, 0x05)  # 03 00 05 <query> <u32 us>
_MIN_PERIOD_US = 100


def _check_system_values(motor_id: int, command: SystemCommand) -> None:
    if isinstance(command, ChangeId):
        if motor_id == BROADCAST_ID:
            raise ProtocolError("change id by broadcast would give every motor the same id")
        _check_motor_id(command.new_id, broadcast=False)
    elif isinstance(command, CommandTimeout):
        if not isinstance(command.timeout_ms, int) or command.timeout_ms not in COMMAND_TIMEOUT_MS:
            raise ProtocolError(f"timeout_ms={command.timeout_ms!r} outside {COMMAND_TIMEOUT_MS.start}.."
                                f"{COMMAND_TIMEOUT_MS.stop - 1}")
    elif isinstance(command, PeriodicReply):
        period = command.period_us
        if not isinstance(period, int) or not (period == 0 or _MIN_PERIOD_US <= period < 1 << 32):
            raise ProtocolError(f"period_us={period!r}: 0 (off) or {_MIN_PERIOD_US}..2**32-1")


def encode_system_command(
    motor_id: int, command: SystemCommand, *, table: FirmwareTable, dtype: DataType = DataType.INT16
) -> tuple[int, bytes]:
    """A system command frame for one motor (state request, version query, command timeout, periodic reply,
    ...), in the firmware table's codes."""
    if dtype is not DataType.INT16 and not isinstance(command, StateRequest):
        raise ProtocolError(f"{type(command).__name__} travels in int16 frames, not {dtype.name}")
    arbitration_id = send_id(motor_id, dtype)
    _check_system_values(motor_id, command)
    if isinstance(command, StateRequest):
        body = bytes([_QUERY_ONLY, table.query_code(command.query)])
    elif isinstance(command, VersionQuery):
        body = bytes([_QUERY_ONLY, command.item.value])
    elif isinstance(command, CommandTimeout):
        body = bytes([_TIMEOUT, _TIMEOUT_REGISTER]) + struct.pack("<H", command.timeout_ms)
    elif isinstance(command, PeriodicReply):
        body = bytes([_SYSTEM, *_PERIODIC_SELECT, table.query_code(command.query)])
        body += struct.pack("<I", command.period_us)
    else:
        body = bytes([_SYSTEM, _SYSTEM_CONFIG, _SYSTEM_OPERATIONS[type(command)]])
        if isinstance(command, ChangeId):
            body += bytes([command.new_id])
    return arbitration_id, body


def _parse_system_body(data: bytes, table: FirmwareTable) -> SystemCommand:
    if data[:1] == bytes([_QUERY_ONLY]):
        _check_length("query", data, 2)
        if data[1] in _VERSION_ITEM_CODES:
            return VersionQuery(VersionItem(data[1]))
        return StateRequest(table.query_for(data[1]))
    if data[:2] == bytes([_TIMEOUT, _TIMEOUT_REGISTER]):
        _check_length("command timeout", data, 4)
        return CommandTimeout(struct.unpack_from("<H", data, 2)[0])
    if data[:3] == bytes([_SYSTEM, *_PERIODIC_SELECT]):
        _check_length("periodic reply", data, 8)
        return PeriodicReply(table.query_for(data[3]), struct.unpack_from("<I", data, 4)[0])
    if data[:2] == bytes([_SYSTEM, _SYSTEM_CONFIG]) and len(data) >= 3:
        operation = _OPERATION_BY_CODE.get(data[2])
        if operation is ChangeId:
            _check_length("change id", data, 4)
            return ChangeId(data[3])
        if operation is not None:
            _check_length(operation.__name__, data, 3)
            return operation()
    raise ProtocolError(f"unknown system command [{data.hex(' ')}]")


def decode_system_command(
    arbitration_id: int, data: bytes, *, table: FirmwareTable
) -> tuple[int, SystemCommand]:
    """Motor side: ``(motor id or 0x7F, command)``."""
    frame = _single_command_id(arbitration_id, "system command")
    command = _parse_system_body(bytes(data), table)
    if frame.dtype is not DataType.INT16 and not isinstance(command, StateRequest):
        raise ProtocolError(f"system commands travel in int16 frames, not {frame.dtype.name}")
    _check_system_values(frame.target, command)
    return frame.target, command


# ---------------------------------------------------------------------------------------------------------
# Identification replies and acknowledgements (int16 reply ids)

class VersionLayout(enum.Enum):
    """The two layouts HighTorque's sources give for the answer to ``00 04`` / ``00 05``."""

    BYTES = "bytes"  # [item, patch, minor, major]: motor.c's current parser, the newer FDCan_Protocol.md
    PACKED = "packed"  # [any, B5, 02|03, patch | minor_hi << 4, minor_lo | major << 4]: FDCan_Protocol.md 3.2


@dataclass(frozen=True)
class VersionReply:
    motor_id: int
    item: VersionItem  # FIRMWARE or HARDWARE
    version: Version
    layout: VersionLayout


_PACKED_MARKER = 0xB5
_PACKED_KIND = {VersionItem.FIRMWARE: 0x02, VersionItem.HARDWARE: 0x03}
_PACKED_ITEM = {code: item for item, code in _PACKED_KIND.items()}
_VERSION_ITEM_BYTES = frozenset(item.value for item in _PACKED_KIND)
_VERSION_BYTES_SIZE = 4
_PACKED_SIZE = 5
_MODEL_REPLY = VersionItem.MODEL.value
_ACKNOWLEDGEMENT = 0x03
_ACKNOWLEDGEMENT_SIZE = 2


def encode_version_reply(
    motor_id: int, item: VersionItem, version: Version, layout: VersionLayout = VersionLayout.BYTES
) -> tuple[int, bytes]:
    """Motor side: the answer to a firmware or hardware version query."""
    if item not in _PACKED_KIND:
        raise ProtocolError(f"{item.name} is answered by encode_model_reply")
    bits = (4, 8, 4) if layout is VersionLayout.PACKED else (8, 8, 8)
    for name, width in zip(("major", "minor", "patch"), bits, strict=True):
        value = getattr(version, name)
        if not isinstance(value, int) or not 0 <= value < 1 << width:
            raise ProtocolError(f"version {name}={value!r} does not fit {width} bits ({layout.value} layout)")
    if layout is VersionLayout.BYTES:
        body = bytes([item.value, version.patch, version.minor, version.major])
    else:
        body = bytes([0x00, _PACKED_MARKER, _PACKED_KIND[item], version.patch | (version.minor >> 4) << 4,
                      (version.minor & 0x0F) | version.major << 4])
    return reply_id(motor_id, DataType.INT16), body


def _packed_version(data: bytes) -> Version:
    # HighTorque's parser ORs the two minor nibbles unshifted: the same number while minor < 16.
    return Version(data[4] >> 4, (data[3] >> 4) << 4 | (data[4] & 0x0F), data[3] & 0x0F)


def decode_version_reply(arbitration_id: int, data: bytes) -> VersionReply:
    """Host side: either layout; the packed one's minor byte is split over two nibbles as its table says."""
    frame = _reply_frame(arbitration_id, "version reply")
    data = bytes(data)
    if len(data) == _PACKED_SIZE and data[1] == _PACKED_MARKER and data[2] in _PACKED_ITEM:
        return VersionReply(frame.sender, _PACKED_ITEM[data[2]], _packed_version(data), VersionLayout.PACKED)
    if len(data) == _VERSION_BYTES_SIZE and data[0] in _VERSION_ITEM_BYTES:
        return VersionReply(frame.sender, VersionItem(data[0]), Version(data[3], data[2], data[1]),
                            VersionLayout.BYTES)
    raise ProtocolError(f"not a version reply in a known layout: {data.hex(' ')}")


@dataclass(frozen=True)
class ReportedModel:
    """A model reply's bytes: ASCII (``5036_02``) or, from older firmware, one hex digit per byte's low
    nibble (the underscore then reads F)."""

    raw: bytes

    @property
    def is_ascii(self) -> bool:
        return all(0x20 < byte < 0x7F for byte in self.raw)

    def __str__(self) -> str:
        if self.is_ascii:
            return self.raw.decode("ascii")
        return "".join("_" if nibble == 0x0F else f"{nibble:X}" for nibble in (b & 0x0F for b in self.raw))

    def matches(self, name: str) -> bool:
        """Whether the motor said robot.yaml's model name, in whichever layout it used."""
        expected = name.encode("ascii", "replace")
        if self.is_ascii:
            return self.raw == expected
        return [b & 0x0F for b in self.raw] == [b & 0x0F for b in expected]


_MAX_MODEL_BYTES = 62  # a 64-byte FD frame less the code and the length byte


def encode_model_reply(motor_id: int, model: str, *, nibbles: bool = False) -> tuple[int, bytes]:
    """Motor side: ``[0x07, n, n bytes]``: the model's ASCII, or with ``nibbles`` their low nibbles only."""
    if not model.isascii() or not model.isprintable() or not 0 < len(model) <= _MAX_MODEL_BYTES:
        raise ProtocolError(f"model {model!r} is not 1..{_MAX_MODEL_BYTES} printable ASCII characters")
    raw = bytes(b & 0x0F for b in model.encode()) if nibbles else model.encode()
    return reply_id(motor_id, DataType.INT16), _pad(bytes([_MODEL_REPLY, len(raw)]) + raw)


def decode_model_reply(arbitration_id: int, data: bytes) -> tuple[int, ReportedModel]:
    """A model reply: the motor id and the model it reports."""
    frame = _reply_frame(arbitration_id, "model reply")
    data = bytes(data)
    if len(data) < 2 or data[0] != _MODEL_REPLY:
        raise ProtocolError(f"not a model reply: {data.hex(' ')}")
    if not 0 < data[1] <= _MAX_MODEL_BYTES:
        raise ProtocolError(f"model reply length byte {data[1]} outside 1..{_MAX_MODEL_BYTES}: {data.hex(' ')}")
    _check_length("model reply", data, 2 + data[1])
    return frame.sender, ReportedModel(data[2:2 + data[1]])


@dataclass(frozen=True)
class Acknowledgement:
    """``03 <result>``: a motor's answer to a ``03 ..`` system command (motor.c's parser)."""

    motor_id: int
    result: int  # 0: done; anything else is the firmware's reason code

    @property
    def ok(self) -> bool:
        return self.result == 0


def encode_acknowledgement(motor_id: int, result: int = 0) -> tuple[int, bytes]:
    """A motor's acknowledgement of a system command (what the mock sends)."""
    return reply_id(motor_id, DataType.INT16), bytes([_ACKNOWLEDGEMENT, _byte("result", result)])


def decode_acknowledgement(arbitration_id: int, data: bytes) -> Acknowledgement:
    """A motor's acknowledgement of a system command: its id and result code."""
    frame = _reply_frame(arbitration_id, "acknowledgement")
    data = bytes(data)
    if data[:1] != bytes([_ACKNOWLEDGEMENT]):
        raise ProtocolError(f"not an acknowledgement: {data.hex(' ')}")
    _check_length("acknowledgement", data, _ACKNOWLEDGEMENT_SIZE)
    return Acknowledgement(frame.sender, data[1])
