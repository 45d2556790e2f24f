"""Motor frames: one motor's command and state reply, and the one-to-many frames that command up to 30 motors at
once. Host side (what the bus sends and reads): `encode_command`, `decode_reply`, `encode_mit_many`,
`encode_enable_many`; motor side (what the mock's firmware reads and answers): the other four."""

from __future__ import annotations

import enum
import struct
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from hiwalk.hal.protocol.tables import (
    _SYSTEM_LEAD_BYTES,
    REPORTED_ONLY_MODES,
    DataType,
    FirmwareTable,
    Mode,
    ProtocolError,
    Query,
)
from hiwalk.hal.protocol.wire import (
    _COMMAND_BIT,
    _INT16,
    _TYPE_SHIFT,
    _WIRE,
    PAD_BYTE,
    _byte,
    _check_length,
    _Layout,
    _pad,
    _Quantity,
    _reply_frame,
    _single_command_id,
    _words,
    fd_length,
    parse_id,
    reply_id,
    send_id,
)

# ---------------------------------------------------------------------------------------------------------
# Motor commands and state replies

@dataclass(frozen=True)
class MotorCommand:
    """One motor's set-point in SI units; fields the mode does not carry are ignored when encoding."""

    mode: Mode
    position: float = 0.0  # rad
    velocity: float = 0.0  # rad/s
    torque: float = 0.0  # Nm (feed-forward in MIT)
    kp: float = 0.0  # Nm/rad
    kd: float = 0.0  # Nm·s/rad
    max_velocity: float = 0.0  # rad/s: POS_VEL_TQE, POS_VEL_ACC
    max_torque: float = 0.0  # Nm: POS_VEL_TQE
    acceleration: float = 0.0  # rad/s²: VEL_ACC, POS_VEL_ACC
    voltage: float = 0.0  # V, q axis: VOLT
    current: float = 0.0  # A, q axis: CUR


@dataclass(frozen=True)
class MotorState:
    """A decoded state reply; fields the reply's query does not carry are None."""

    motor_id: int
    mode: Mode | None  # None in a CLASSIC_STATE reply
    fault: int  # see Fault / describe_fault
    position: float | None = None  # rad
    velocity: float | None = None  # rad/s
    torque: float | None = None  # Nm
    temperature: float | None = None  # °C
    count: int | None = None
    query: Query = Query.STATE
    current_d: float | None = None  # A, d axis (a CURRENTS reply)
    current_q: float | None = None  # A, q axis
    mode_code: int | None = None  # the mode byte as sent; what Mode.UNKNOWN stood for


_P, _V, _A, _T = _Quantity.POSITION, _Quantity.VELOCITY, _Quantity.ACCELERATION, _Quantity.TORQUE
_G = _Quantity.GAIN
_MIT_FIELDS = (("position", _P), ("velocity", _V), ("torque", _T), ("kp", _G), ("kd", _G))
_COMMAND_LAYOUT: dict[Mode, _Layout] = {
    Mode.STOP: (),
    Mode.BRAKE: (),
    Mode.VOLT: ((None, _Quantity.VOLTAGE), ("voltage", _Quantity.VOLTAGE)),  # None: the d axis, sent as 0
    Mode.CUR: ((None, _Quantity.CURRENT), ("current", _Quantity.CURRENT)),
    Mode.TQE: (("torque", _T),),
    Mode.VEL: (("velocity", _V),),
    Mode.POS: (("position", _P),),
    Mode.VEL_ACC: (("velocity", _V), ("acceleration", _A)),
    Mode.POS_VEL_TQE: (("position", _P), ("max_velocity", _V), ("max_torque", _T)),
    Mode.POS_VEL_ACC: (("position", _P), ("max_velocity", _V), ("acceleration", _A)),
    Mode.MIT: _MIT_FIELDS,
}
_STATE_FIELDS: _Layout = (("position", _P), ("velocity", _V), ("torque", _T))
# query -> (reply carries the mode byte, fields after the fault byte)
_REPLY_LAYOUT: dict[Query, tuple[bool, _Layout]] = {
    Query.MODE_FAULT_COUNT: (True, (("count", _Quantity.COUNT),)),
    Query.STATE: (True, _STATE_FIELDS),
    Query.STATE_TEMP: (True, (("temperature", _Quantity.TEMPERATURE), *_STATE_FIELDS)),
    Query.CLASSIC_STATE: (False, _STATE_FIELDS),
    Query.CURRENTS: (True, (("current_d", _Quantity.CURRENT), ("current_q", _Quantity.CURRENT))),
}


def encode_command(
    motor_id: int,
    command: MotorCommand,
    *,
    table: FirmwareTable,
    dtype: DataType = DataType.INT16,
    query: Query = Query.STATE,
) -> tuple[int, bytes]:
    """``[mode, query, params...]`` for one motor (or 0x7F, all of them)."""
    if command.mode in REPORTED_ONLY_MODES:
        raise ProtocolError(f"mode {command.mode.name} is reported by motors, it cannot be commanded")
    arbitration_id = send_id(motor_id, dtype)
    layout = _COMMAND_LAYOUT[command.mode]
    names = [name or "d axis" for name, _ in layout]
    values = [0.0 if name is None else getattr(command, name) for name, _ in layout]
    words = _words(layout, _WIRE[dtype], table).pack(names, values)
    return arbitration_id, _pad(bytes([table.mode_code(command.mode), table.query_code(query)]) + words)


def decode_command(
    arbitration_id: int, data: bytes, *, table: FirmwareTable
) -> tuple[int, MotorCommand, Query]:
    """Motor side: ``(motor id or 0x7F, command, query to answer with)``."""
    frame = _single_command_id(arbitration_id, "motor command")
    data = bytes(data)
    if len(data) < 2:
        raise ProtocolError(f"motor command: {len(data)} bytes, at least 2 needed")
    if data[0] in _SYSTEM_LEAD_BYTES:
        raise ProtocolError(f"lead byte 0x{data[0]:02X} marks a system command (decode_system_command)")
    mode = table.mode_for(data[0])
    if mode in REPORTED_ONLY_MODES:
        raise ProtocolError(f"mode {mode.name} cannot be commanded")
    query = table.query_for(data[1])
    layout = _COMMAND_LAYOUT[mode]
    wire = _WIRE[frame.dtype]
    _check_length(f"{mode.name} command ({wire.name})", data, 2 + wire.size * len(layout))
    return frame.target, MotorCommand(mode, **_words(layout, wire, table).unpack(data, 2)), query


def encode_reply(
    state: MotorState, *, table: FirmwareTable, query: Query = Query.STATE, dtype: DataType = DataType.INT16
) -> tuple[int, bytes]:
    """Motor side: the state reply ``[query, mode, fault, fields...]`` the command's query asked for."""
    arbitration_id = reply_id(state.motor_id, dtype)
    carries_mode, layout = _REPLY_LAYOUT[query]
    body = bytearray([table.query_code(query)])
    if carries_mode:
        if state.mode is None:
            raise ProtocolError(f"a {query.name} reply carries the mode, state.mode is None")
        if state.mode is Mode.UNKNOWN:
            if state.mode_code is None or table.reported_mode(state.mode_code) is not Mode.UNKNOWN:
                raise ProtocolError(f"Mode.UNKNOWN needs a mode_code the table lacks, got {state.mode_code!r}")
            body.append(_byte("mode_code", state.mode_code))
        else:
            body.append(table.mode_code(state.mode))
    body.append(_byte("fault", state.fault))
    names = [name for name, _ in layout]
    values = [getattr(state, name) for name in names]
    if None in values:
        name = names[values.index(None)]
        raise ProtocolError(f"a {query.name} reply carries {name}, state.{name} is None")
    return arbitration_id, _pad(bytes(body) + _words(layout, _WIRE[dtype], table).pack(names, values))


def decode_reply(arbitration_id: int, data: bytes, *, table: FirmwareTable) -> MotorState:
    """Host side: a state reply."""
    frame = _reply_frame(arbitration_id, "motor reply")
    data = bytes(data)
    if not data:
        raise ProtocolError("motor reply: empty payload")
    query = table.query_for(data[0])
    carries_mode, layout = _REPLY_LAYOUT[query]
    header = 3 if carries_mode else 2
    wire = _WIRE[frame.dtype]
    _check_length(f"{query.name} reply ({wire.name})", data, header + wire.size * len(layout))
    mode, mode_code = (table.reported_mode(data[1]), data[1]) if carries_mode else (None, None)
    values = _words(layout, wire, table).unpack(data, header)
    return MotorState(frame.sender, mode, data[header - 1], query=query, mode_code=mode_code,
                      **values)  # type: ignore[arg-type]


# ---------------------------------------------------------------------------------------------------------
# One-to-many frames (int16 only; id 0x18000 | block code, bit 7 of the block code is the one-to-many flag)

MANY_MAX_MOTOR_ID = 30
_MANY_PREFIX = DataType.INT16.value << _TYPE_SHIFT | _COMMAND_BIT
_MIT_MANY_FIRST_BLOCK = 0x98  # 0x98..0x9C: motors 1-6, 7-12, ... 25-30
_MIT_MANY_SLOTS = 6
_MIT_SLOT_SIZE = _INT16.size * len(_MIT_FIELDS)
_UNSET_MIT_SLOT = struct.pack(f"<{len(_MIT_FIELDS)}h", *[_INT16.unset] * len(_MIT_FIELDS))


class ManyAction(enum.Enum):
    """One-to-many enable frames: one byte per motor 1..30 (1 = act), value = block code."""

    STOP = 0x85
    BRAKE = 0x86
    REBOOT = 0x87
    SET_ZERO = 0x88


def _many_frame(block: int, slots: bytes, query_code: int) -> tuple[int, bytes]:
    size = fd_length(len(slots) + 1)
    return _MANY_PREFIX | block, slots + bytes([PAD_BYTE]) * (size - len(slots) - 1) + bytes([query_code])


def _many_block(arbitration_id: int) -> int:
    frame = parse_id(arbitration_id)
    if not frame.is_command or not frame.one_to_many or frame.mit or frame.dtype is not DataType.INT16:
        raise ProtocolError(f"id 0x{arbitration_id:X} is not an int16 one-to-many command")
    return arbitration_id & 0xFF


def _check_many_motor_id(motor_id: object) -> int:
    if isinstance(motor_id, int) and not isinstance(motor_id, bool) and 1 <= motor_id <= MANY_MAX_MOTOR_ID:
        return motor_id
    raise ProtocolError(f"motor id {motor_id!r} outside the one-to-many range 1..{MANY_MAX_MOTOR_ID}")


def encode_mit_many(
    commands: Mapping[int, MotorCommand], *, table: FirmwareTable, query: Query = Query.STATE
) -> list[tuple[int, bytes]]:
    """MIT set-points for motors 1..30, six per 64-byte frame; only blocks holding a command are sent.

    The firmware skips slots holding the 'unset' marker, so a motor missing from ``commands`` keeps its
    last command. Each addressed motor answers with its own state reply.
    """
    blocks: dict[int, list[bytes]] = {}
    for motor_id, command in sorted(commands.items()):
        index, slot = divmod(_check_many_motor_id(motor_id) - 1, _MIT_MANY_SLOTS)
        if command.mode is not Mode.MIT:
            raise ProtocolError(f"motor {motor_id}: MIT blocks carry MIT commands, not {command.mode.name}")
        slots = blocks.setdefault(index, [_UNSET_MIT_SLOT] * _MIT_MANY_SLOTS)
        slots[slot] = _words(_MIT_FIELDS, _INT16, table).pack(
            [f"motor {motor_id} {name}" for name, _ in _MIT_FIELDS],
            [getattr(command, name) for name, _ in _MIT_FIELDS])
    query_code = table.query_code(query)
    return [_many_frame(_MIT_MANY_FIRST_BLOCK + index, b"".join(slots), query_code)
            for index, slots in sorted(blocks.items())]


def decode_mit_many(
    arbitration_id: int, data: bytes, *, table: FirmwareTable
) -> tuple[dict[int, MotorCommand], Query]:
    """Motor side: ``({motor id: command} for the addressed slots, query)``."""
    index = _many_block(arbitration_id) - _MIT_MANY_FIRST_BLOCK
    if not 0 <= index < MANY_MAX_MOTOR_ID // _MIT_MANY_SLOTS:
        raise ProtocolError(f"id 0x{arbitration_id:X} is not an MIT block (0x98..0x9C)")
    data = bytes(data)
    _check_length("MIT one-to-many frame", data, _MIT_MANY_SLOTS * _MIT_SLOT_SIZE + 1)
    query = table.query_for(data[-1])
    commands: dict[int, MotorCommand] = {}
    for slot in range(_MIT_MANY_SLOTS):
        chunk = data[slot * _MIT_SLOT_SIZE:(slot + 1) * _MIT_SLOT_SIZE]
        if chunk != _UNSET_MIT_SLOT:
            motor_id = index * _MIT_MANY_SLOTS + slot + 1
            commands[motor_id] = MotorCommand(Mode.MIT, **_words(_MIT_FIELDS, _INT16, table).unpack(chunk, 0))
    return commands, query


def encode_enable_many(
    action: ManyAction, motor_ids: Iterable[int], *, table: FirmwareTable, query: Query = Query.STATE
) -> tuple[int, bytes]:
    """Stop, brake, reboot or re-zero any of motors 1..30 with one frame."""
    flags = bytearray(MANY_MAX_MOTOR_ID)
    for motor_id in motor_ids:
        flags[_check_many_motor_id(motor_id) - 1] = 1
    return _many_frame(action.value, bytes(flags), table.query_code(query))


def decode_enable_many(
    arbitration_id: int, data: bytes, *, table: FirmwareTable
) -> tuple[ManyAction, frozenset[int], Query]:
    """A one-to-many enable frame: its action, the motors it names and the state it asks them for."""
    block = _many_block(arbitration_id)
    try:
        action = ManyAction(block)
    except ValueError:
        raise ProtocolError(f"id 0x{arbitration_id:X} is not an enable block (0x85..0x88)") from None
    data = bytes(data)
    _check_length(f"{action.name} one-to-many frame", data, MANY_MAX_MOTOR_ID + 1)
    flags = data[:MANY_MAX_MOTOR_ID]
    if any(flag > 1 for flag in flags):
        raise ProtocolError(f"{action.name} one-to-many frame: enable bytes are 0 or 1, got {flags.hex(' ')}")
    motors = frozenset(index + 1 for index, flag in enumerate(flags) if flag)
    return action, motors, table.query_for(data[-1])
