"""HighTorque motor CAN protocol (firmware >= v0.3.3) as pure, table-driven encode/decode functions.

No I/O here: every function maps SI values to ``(arbitration_id, payload)`` or back. Callers see rad,
rad/s, rad/s², Nm, Nm/rad, Nm·s/rad, V, A and °C; output-shaft revolutions and wire scales stay inside.

Frame families (29-bit extended ids, little-endian payloads):

- motor command   ``send_id(motor, dtype)``: ``[mode, query, params...]`` in the id's data type
- system command  int16 send id: ``00 <query>`` state request, ``00 04|05|07`` identification queries,
  ``03 03 01|02|03`` reboot / save / set zero, ``03 03 04 <id>`` change id, ``05 1F <u16 ms>`` command
  timeout, ``03 00 05 <query> <u32 us>`` periodic state replies
- state reply     ``reply_id(motor, dtype)``: ``[query, mode, fault, fields...]`` (0x0E: no mode byte)
- identification  int16 reply id: ``04|05 patch minor major`` (or the packed ``.. B5 02|03 ..`` layout),
  ``07 n <n ASCII bytes>`` (or their low nibbles); acknowledgement ``03 <result>``
- one-to-many     ``0x18000 | block``: per-motor slots, then padding, the query code in the last byte
- CAN-MIT         ``0x58000 | motor``: 8 bit-packed bytes (classic CAN firmware)

HighTorque's older protocol (SDK 3.3.6, ``new_协议.txt``: int16 ids ``0x08000 | motor``, every mode from
BRAKE on one code lower, state query 0x06) is not spoken: ``encode_older_version_query`` only lets the
start-up probe recognise a motor that runs it, so that it is refused before anything moves.

Decisions the bus and mock authors rely on:

- CAN-FD payloads are padded to the next valid FD length with ``PAD_BYTE``; decoders accept the exact
  and the padded length and ignore what the pad bytes hold.
- The most negative wire integer (0x8000, 0x80000000) and NaN are the firmware's "unset" marker (no
  limit / motor not addressed). Encoders refuse values that would produce it; decoders refuse it, except
  for a whole one-to-many slot, which means "this motor is not addressed".
- Values round to the nearest wire step; a value outside the wire range is refused, never clipped.
  HighTorque's SDK truncates (a C cast) instead: the two differ by at most one step, rounding halves the
  worst error and is symmetric about zero, where truncation pulls every value towards it.
- MIT gains travel per output revolution (the HighTorque SDK multiplies Nm/rad by 2π);
  ``FirmwareTable.gains_per_revolution`` switches that.
- A reply is never lost to a mode byte the table does not name: it decodes as ``Mode.UNKNOWN`` with the
  byte in ``MotorState.mode_code``, position, velocity and torque kept.

Assumptions not settled by HighTorque's documents (unverified on hardware):

- the 0x0A count is an unsigned integer as wide as the frame's data type (u32 in float frames);
- ``Mode.NONE`` (0x00, no control mode) and ``Mode.FAULT`` (0x04) are the codes a motor reports outside
  the commanded modes (from new_协议.txt's mode enum); they cannot be commanded;
- a CAN-MIT frame carries no query code: classic firmware answers it with ``Query.CLASSIC_STATE``;
- the command timeout is 1..32767 ms (the SDK passes it as int16); what 0 does is undocumented.
"""

from __future__ import annotations

import enum
import functools
import math
import numbers
import struct
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType


class ProtocolError(ValueError):
    """A value that does not encode, or a frame that does not decode; the message says why."""


class DataType(enum.Enum):
    """The 2-bit data-type field (bits 17:16) of the 29-bit id."""

    ONE_TO_MANY_INT16 = 0
    INT16 = 1
    INT32 = 2
    FLOAT32 = 3


class Mode(enum.Enum):
    """Control modes; their numeric codes come from a FirmwareTable."""

    STOP = "stop"  # phases open, the motor freewheels
    BRAKE = "brake"  # phases shorted: speed-proportional damping
    VOLT = "volt"  # q-axis voltage (d axis held at 0)
    CUR = "cur"  # q-axis current (d axis held at 0)
    TQE = "tqe"
    VEL = "vel"
    POS = "pos"
    VEL_ACC = "vel_acc"
    POS_VEL_TQE = "pos_vel_tqe"  # position with a velocity and a torque limit
    POS_VEL_ACC = "pos_vel_acc"  # trapezoidal profile
    MIT = "mit"  # tau = kp (pos* - pos) + kd (vel* - vel) + torque
    NONE = "none"  # reported only: no control mode yet
    FAULT = "fault"  # reported only: a fault has latched
    UNKNOWN = "unknown"  # reported only: a mode byte the table does not name (MotorState.mode_code has it)


REPORTED_ONLY_MODES = frozenset({Mode.NONE, Mode.FAULT, Mode.UNKNOWN})


class Query(enum.Enum):
    """What a state reply carries; the command's query code selects it."""

    MODE_FAULT_COUNT = "mode_fault_count"  # mode, fault, count of commands received
    STATE = "state"  # mode, fault, position, velocity, torque
    STATE_TEMP = "state_temp"  # mode, fault, temperature, position, velocity, torque
    CLASSIC_STATE = "classic_state"  # fault, position, velocity, torque (fits a classic 8-byte frame)
    CURRENTS = "currents"  # mode, fault, d-axis and q-axis current


class VersionItem(enum.Enum):
    """Identification queries; the value is the query byte of ``00 <item>``."""

    FIRMWARE = 0x04
    HARDWARE = 0x05
    MODEL = 0x07


_VERSION_ITEM_CODES = frozenset(item.value for item in VersionItem)


@dataclass(frozen=True, order=True)
class Version:
    major: int
    minor: int
    patch: int

    def __str__(self) -> str:
        return f"{self.major}.{self.minor}.{self.patch}"


class Fault(enum.IntEnum):
    """Fault codes (byte 2 of a state reply)."""

    NONE = 0x00
    NOT_CALIBRATED = 0x0A
    CURRENT_CALIBRATION = 0x0B
    DRIVER_CALIBRATION = 0x0C
    DRIVER = 0x0D
    PWM_OVERRUN = 0x0E
    CONTROL_LOOP_OVERRUN = 0x0F
    ADC_TIMEOUT = 0x10
    OVER_VOLTAGE = 0x11
    UNDER_VOLTAGE = 0x12
    MOSFET_OVER_TEMPERATURE = 0x13
    MOTOR_OVER_TEMPERATURE = 0x14
    COMMUNICATION_TIMEOUT = 0x15
    POSITION_LIMIT = 0x16


_FAULT_TEXT = {
    Fault.NONE: "no fault",
    Fault.NOT_CALIBRATED: "not calibrated",
    Fault.CURRENT_CALIBRATION: "current calibration failed",
    Fault.DRIVER_CALIBRATION: "driver calibration failed",
    Fault.DRIVER: "gate driver fault",
    Fault.PWM_OVERRUN: "PWM cycle overrun (duty cycle too high)",
    Fault.CONTROL_LOOP_OVERRUN: "control loop took longer than 4 ms",
    Fault.ADC_TIMEOUT: "ADC conversion timeout",
    Fault.OVER_VOLTAGE: "bus over-voltage",
    Fault.UNDER_VOLTAGE: "bus under-voltage",
    Fault.MOSFET_OVER_TEMPERATURE: "MOSFET over-temperature",
    Fault.MOTOR_OVER_TEMPERATURE: "motor over-temperature",
    Fault.COMMUNICATION_TIMEOUT: "command timeout (no command within the set timeout)",
    Fault.POSITION_LIMIT: "position limit exceeded",
}


def describe_fault(code: int) -> str:
    """A human-readable text for a fault byte, known or not."""
    try:
        return f"{_FAULT_TEXT[Fault(code)]} (0x{code:02X})"
    except ValueError:
        return f"unknown fault 0x{code:02X}"


# Lead bytes of system commands; no commandable mode may use them.
_QUERY_ONLY = 0x00
_SYSTEM = 0x03
_TIMEOUT = 0x05
_SYSTEM_LEAD_BYTES = frozenset({_QUERY_ONLY, _SYSTEM, _TIMEOUT})


@dataclass(frozen=True)
class FirmwareTable:
    """Everything that differs between HighTorque firmware releases."""

    name: str
    mode_codes: Mapping[Mode, int] = field(hash=False)
    query_codes: Mapping[Query, int] = field(hash=False)
    min_version: Version  # the oldest motor firmware that speaks this table
    fd: bool = True  # its frames need CAN-FD (MIT and state frames exceed 8 bytes)
    gains_per_revolution: bool = True  # MIT kp/kd on the wire in Nm/rev and Nm·s/rev (else per rad)
    _mode_by_code: Mapping[int, Mode] = field(init=False, repr=False, compare=False, hash=False)
    _query_by_code: Mapping[int, Query] = field(init=False, repr=False, compare=False, hash=False)

    def __post_init__(self) -> None:
        modes = dict(self.mode_codes)
        queries = dict(self.query_codes)
        for what, codes in (("mode", modes), ("query", queries)):
            if len(set(codes.values())) != len(codes):
                raise ProtocolError(f"firmware {self.name!r}: two {what}s share a code: {codes}")
        if Mode.UNKNOWN in modes:
            raise ProtocolError(f"firmware {self.name!r}: UNKNOWN stands for the codes a table lacks")
        for mode, code in modes.items():
            if mode not in REPORTED_ONLY_MODES and code in _SYSTEM_LEAD_BYTES:
                raise ProtocolError(f"firmware {self.name!r}: {mode.name} 0x{code:02X} is a system byte")
        for query, code in queries.items():
            if code in _VERSION_ITEM_CODES:
                raise ProtocolError(f"firmware {self.name!r}: {query.name} 0x{code:02X} is a version query")
        object.__setattr__(self, "mode_codes", MappingProxyType(modes))
        object.__setattr__(self, "query_codes", MappingProxyType(queries))
        object.__setattr__(self, "_mode_by_code", MappingProxyType({c: m for m, c in modes.items()}))
        object.__setattr__(self, "_query_by_code", MappingProxyType({c: q for q, c in queries.items()}))

    def mode_code(self, mode: Mode) -> int:
        try:
            return self.mode_codes[mode]
        except KeyError:
            raise ProtocolError(f"firmware {self.name!r} has no code for mode {mode!r}") from None

    def mode_for(self, code: int) -> Mode:
        try:
            return self._mode_by_code[code]
        except KeyError:
            raise ProtocolError(f"firmware {self.name!r}: unknown mode code 0x{code:02X}") from None

    def reported_mode(self, code: int) -> Mode:
        """The mode a reply's mode byte names; UNKNOWN for a byte the table lacks (never an error)."""
        return self._mode_by_code.get(code, Mode.UNKNOWN)

    def query_code(self, query: Query) -> int:
        try:
            return self.query_codes[query]
        except KeyError:
            raise ProtocolError(f"firmware {self.name!r} has no code for query {query!r}") from None

    def query_for(self, code: int) -> Query:
        try:
            return self._query_by_code[code]
        except KeyError:
            raise ProtocolError(f"firmware {self.name!r}: unknown query code 0x{code:02X}") from None


FIRMWARE_TABLES: dict[str, FirmwareTable] = {
    table.name: table
    for table in (
        # motor_fdcan_h730: FDCan_Protocol.md tables 1, 3 and 4 (mode, one-to-many and scale tables), the
        # query codes of its section 1.4 and of hightorque_fdcan.c (0x0D currents, 0x0E without mode).
        FirmwareTable(
            name="hightorque-v0.3.3",
            mode_codes={
                Mode.NONE: 0x00, Mode.STOP: 0x01, Mode.FAULT: 0x04, Mode.BRAKE: 0x18, Mode.VOLT: 0x19,
                Mode.CUR: 0x1A, Mode.TQE: 0x1B, Mode.VEL: 0x1C, Mode.POS: 0x1D, Mode.VEL_ACC: 0x1E,
                Mode.POS_VEL_TQE: 0x1F, Mode.POS_VEL_ACC: 0x20, Mode.MIT: 0x21,
            },
            query_codes={
                Query.MODE_FAULT_COUNT: 0x0A, Query.STATE: 0x0B, Query.STATE_TEMP: 0x0C,
                Query.CURRENTS: 0x0D, Query.CLASSIC_STATE: 0x0E,
            },
            min_version=Version(0, 3, 3),
        ),
    )
}
COMMAND_TIMEOUT_MS = range(1, 0x8000)  # what `05 1F <ms>` can carry: the SDK's int16, and 0 undocumented


def firmware_table(name: str) -> FirmwareTable:
    """The frame table of a firmware named in robot.yaml's can.firmware; ProtocolError for an unknown name."""
    try:
        return FIRMWARE_TABLES[name]
    except KeyError:
        known = ", ".join(sorted(FIRMWARE_TABLES))
        raise ProtocolError(f"unknown firmware {name!r}; known: {known}") from None


# ---------------------------------------------------------------------------------------------------------
# Quantities, wire types and the one scale table

class _Quantity(enum.Enum):
    POSITION = "rad"
    VELOCITY = "rad/s"
    ACCELERATION = "rad/s²"
    TORQUE = "Nm"
    VOLTAGE = "V"
    CURRENT = "A"
    GAIN = "Nm/rad (kd: Nm·s/rad)"
    TEMPERATURE = "°C"
    COUNT = "count"


@dataclass(frozen=True)
class _Wire:
    name: str
    signed: str  # struct code of a scaled value
    unsigned: str  # struct code of a count
    size: int

    # Cached: the codec reads them for every word of every frame.
    @functools.cached_property
    def is_float(self) -> bool:
        return self.signed == "f"

    @functools.cached_property
    def largest(self) -> int:
        return (1 << (8 * self.size - 1)) - 1

    @functools.cached_property
    def unset(self) -> int:
        return -(1 << (8 * self.size - 1))


_INT16 = _Wire("int16", "h", "H", 2)
_INT32 = _Wire("int32", "i", "I", 4)
_FLOAT32 = _Wire("float32", "f", "I", 4)
_WIRE = {DataType.ONE_TO_MANY_INT16: _INT16, DataType.INT16: _INT16, DataType.INT32: _INT32,
         DataType.FLOAT32: _FLOAT32}
_FLOAT32_MAX = struct.unpack("<f", b"\xff\xff\x7f\x7f")[0]

# Value in wire units (rev, rev/s, rev/s², Nm, V, A, Nm/rev, °C) x factor = the number on the wire;
# both directions read it.
_SCALE: dict[_Quantity, dict[_Wire, float]] = {
    _Quantity.POSITION: {_INT16: 1e4, _INT32: 1e5, _FLOAT32: 1.0},
    _Quantity.VELOCITY: {_INT16: 4e3, _INT32: 1e5, _FLOAT32: 1.0},
    _Quantity.ACCELERATION: {_INT16: 1e3, _INT32: 1e5, _FLOAT32: 1.0},
    _Quantity.TORQUE: {_INT16: 1e2, _INT32: 1e3, _FLOAT32: 1.0},
    _Quantity.VOLTAGE: {_INT16: 1e1, _INT32: 1e3, _FLOAT32: 1.0},
    _Quantity.CURRENT: {_INT16: 1e1, _INT32: 1e3, _FLOAT32: 1.0},
    _Quantity.GAIN: {_INT16: 1e1, _INT32: 1e3, _FLOAT32: 1.0},
    _Quantity.TEMPERATURE: {_INT16: 1e1, _INT32: 1e3, _FLOAT32: 1.0},
}
_TWO_PI = 2.0 * math.pi


def _wire_units_per_si(quantity: _Quantity, table: FirmwareTable) -> float:
    if quantity in (_Quantity.POSITION, _Quantity.VELOCITY, _Quantity.ACCELERATION):
        return 1.0 / _TWO_PI
    if quantity is _Quantity.GAIN and table.gains_per_revolution:
        return _TWO_PI  # Nm/rad -> Nm/rev
    return 1.0


def _finite(name: str, value: object) -> float:
    if not isinstance(value, numbers.Real):  # numpy scalars register as Real; strings do not
        raise ProtocolError(f"{name}={value!r} is not a number")
    number = float(value)
    if not math.isfinite(number):
        raise ProtocolError(f"{name}={value!r} is not finite")
    return number


def _pack(name: str, value: object, quantity: _Quantity, wire: _Wire, table: FirmwareTable) -> bytes:
    if quantity is _Quantity.COUNT:
        if not isinstance(value, int) or not 0 <= value < 1 << (8 * wire.size):
            raise ProtocolError(f"{name}={value!r} is not an unsigned {8 * wire.size}-bit integer")
        return struct.pack("<" + wire.unsigned, value)
    si = _finite(name, value)
    scale = _SCALE[quantity][wire]
    on_wire = si * _wire_units_per_si(quantity, table) * scale
    if wire.is_float:
        if abs(on_wire) > _FLOAT32_MAX:
            raise ProtocolError(f"{name}={si!r} {quantity.value} overflows float32")
        return struct.pack("<f", on_wire)
    raw = round(on_wire) if math.isfinite(on_wire) else None  # a finite value can overflow once scaled
    # The most negative integer is the firmware's "unset" marker, so the range is symmetric.
    if raw is None or not -wire.largest <= raw <= wire.largest:
        limit = wire.largest / scale / _wire_units_per_si(quantity, table)
        raise ProtocolError(f"{name}={si!r} does not fit {wire.name}: range ±{limit:.7g} {quantity.value}")
    return struct.pack("<" + wire.signed, raw)


_Layout = tuple[tuple[str | None, _Quantity], ...]  # (field name or None for an ignored word, quantity)


def _unpack(layout: _Layout, wire: _Wire, data: bytes, offset: int, table: FirmwareTable) -> dict[str, float]:
    codes = "".join(wire.unsigned if quantity is _Quantity.COUNT else wire.signed for _, quantity in layout)
    values: dict[str, float] = {}
    for (name, quantity), raw in zip(layout, struct.unpack_from("<" + codes, data, offset), strict=True):
        if name is None:
            continue
        if quantity is _Quantity.COUNT:
            values[name] = raw
            continue
        if not math.isfinite(raw) if wire.is_float else raw == wire.unset:
            raise ProtocolError(f"{name} holds the firmware's 'unset' marker ({raw!r})")
        values[name] = raw / _SCALE[quantity][wire] / _wire_units_per_si(quantity, table)
    return values


@dataclass(frozen=True)
class _Words:
    """A layout's words on one wire type, compiled from the tables once: one struct for all of them and each
    word's (scale, wire units per SI unit). `pack` and `unpack` give what _pack and _unpack give word by word;
    a value they would refuse, and a layout with a count, goes word by word, which names the word."""

    layout: _Layout
    wire: _Wire
    table: FirmwareTable
    format: struct.Struct
    scales: tuple[tuple[float, float], ...]
    names: tuple[tuple[int, str], ...]  # (word index, field name) of the fields that are not ignored
    has_count: bool

    def pack(self, names: Sequence[str], values: Sequence[object]) -> bytes:
        if not self.has_count and all(type(value) is float for value in values):
            on_wire = [value * units * scale for value, (scale, units) in zip(values, self.scales, strict=True)]
            if self.wire.is_float:
                if all(abs(number) <= _FLOAT32_MAX for number in on_wire):  # nan and inf are not
                    return self.format.pack(*on_wire)
            else:
                try:
                    raw = [round(number) for number in on_wire]
                except (ValueError, OverflowError):  # nan, inf
                    raw = None
                if raw is not None and all(-self.wire.largest <= number <= self.wire.largest for number in raw):
                    return self.format.pack(*raw)
        return b"".join(_pack(name, value, quantity, self.wire, self.table)
                        for name, value, (_, quantity) in zip(names, values, self.layout, strict=True))

    def unpack(self, data: bytes, offset: int) -> dict[str, float]:
        if not self.has_count:
            raw = self.format.unpack_from(data, offset)
            marked = (not math.isfinite(raw[i]) if self.wire.is_float else raw[i] == self.wire.unset
                      for i, _ in self.names)
            if not any(marked):
                return {name: raw[i] / self.scales[i][0] / self.scales[i][1] for i, name in self.names}
        return _unpack(self.layout, self.wire, data, offset, self.table)


_COMPILED: dict[tuple[int, int, int], _Words] = {}


def _words(layout: _Layout, wire: _Wire, table: FirmwareTable) -> _Words:
    """The compiled words, memoised by identity (hashing the layout's enums costs more than packing it): an
    entry holds its layout, wire and table, so no id it is filed under can be reused while it exists."""
    key = (id(layout), id(wire), id(table))
    words = _COMPILED.get(key)
    if words is None:
        has_count = any(quantity is _Quantity.COUNT for _, quantity in layout)
        codes = "".join(wire.unsigned if quantity is _Quantity.COUNT else wire.signed for _, quantity in layout)
        scales = tuple((1.0, 1.0) if quantity is _Quantity.COUNT
                       else (_SCALE[quantity][wire], _wire_units_per_si(quantity, table))
                       for _, quantity in layout)
        names = tuple((i, name) for i, (name, _) in enumerate(layout) if name is not None)
        words = _COMPILED[key] = _Words(layout, wire, table, struct.Struct("<" + codes), scales, names, has_count)
    return words


# ---------------------------------------------------------------------------------------------------------
# CAN-FD lengths

FD_LENGTHS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)
PAD_BYTE = 0x00  # what HighTorque's SDK leaves in its zero-initialised buffers


def fd_length(size: int) -> int:
    """The smallest valid CAN-FD payload length that holds ``size`` bytes."""
    for length in FD_LENGTHS:
        if length >= size:
            return length
    raise ProtocolError(f"{size} bytes do not fit one CAN-FD frame (64 at most)")


def _pad(body: bytes) -> bytes:
    return body + bytes([PAD_BYTE]) * (fd_length(len(body)) - len(body))


def _check_length(what: str, data: bytes, size: int) -> None:
    padded = fd_length(size)
    if len(data) not in (size, padded):
        expected = f"{size}" if padded == size else f"{size} or {padded} (padded)"
        raise ProtocolError(f"{what}: {len(data)} bytes, expected {expected}")


# ---------------------------------------------------------------------------------------------------------
# Arbitration ids

BROADCAST_ID = 0x7F
MAX_MOTOR_ID = 126
_MIT_BIT = 1 << 18
_TYPE_SHIFT = 16
_COMMAND_BIT = 1 << 15
_SENDER_SHIFT = 8
_MANY_BIT = 1 << 7
_SEVEN_BITS = 0x7F
_LAYOUT_MAX = (1 << 19) - 1  # bits 28:19 are reserved and must be zero


def _check_motor_id(motor_id: object, *, broadcast: bool) -> int:
    is_id = isinstance(motor_id, int) and not isinstance(motor_id, bool)
    if is_id and (1 <= motor_id <= MAX_MOTOR_ID or (broadcast and motor_id == BROADCAST_ID)):
        return motor_id
    allowed = "1..126 or 0x7F (broadcast)" if broadcast else "1..126"
    raise ProtocolError(f"motor id {motor_id!r} outside {allowed}")


def send_id(motor_id: int, dtype: DataType, *, mit: bool = False) -> int:
    """Id of a host-to-motor frame (host sender id 0); ``mit`` sets bit 18 (the CAN-MIT frame)."""
    _check_motor_id(motor_id, broadcast=True)
    return (_MIT_BIT if mit else 0) | dtype.value << _TYPE_SHIFT | _COMMAND_BIT | motor_id


def reply_id(motor_id: int, dtype: DataType) -> int:
    """Id of a motor-to-host reply: the motor id moves to the sender field."""
    _check_motor_id(motor_id, broadcast=False)
    return dtype.value << _TYPE_SHIFT | motor_id << _SENDER_SHIFT


@dataclass(frozen=True)
class FrameId:
    """The fields of a HighTorque 29-bit id."""

    is_command: bool  # bit 15: host to motor
    dtype: DataType
    mit: bool  # bit 18: CAN-MIT frame
    sender: int  # bits 14:8: the motor on a reply, the host (0) on a command
    one_to_many: bool  # bit 7; then bits 7:0 are the block code
    target: int  # bits 6:0: the motor on a command, the host on a reply


@functools.lru_cache(maxsize=1024)  # a robot's frames use a few dozen ids; FrameId is immutable
def parse_id(arbitration_id: int) -> FrameId:
    """An arbitration id's parts: command or reply, data type, MIT flag, sender, one-to-many, target motor."""
    if not 0 <= arbitration_id <= _LAYOUT_MAX:
        raise ProtocolError(f"id 0x{arbitration_id:X} is outside the motor id layout (bits 28:19 must be 0)")
    return FrameId(
        is_command=bool(arbitration_id & _COMMAND_BIT),
        dtype=DataType(arbitration_id >> _TYPE_SHIFT & 0b11),
        mit=bool(arbitration_id & _MIT_BIT),
        sender=arbitration_id >> _SENDER_SHIFT & _SEVEN_BITS,
        one_to_many=bool(arbitration_id & _MANY_BIT),
        target=arbitration_id & _SEVEN_BITS,
    )


def _single_command_id(arbitration_id: int, what: str, *, mit: bool = False) -> FrameId:
    frame = parse_id(arbitration_id)
    if not frame.is_command or frame.one_to_many or frame.mit != mit:
        raise ProtocolError(f"id 0x{arbitration_id:X} is not a {what}")
    if frame.target == 0:
        raise ProtocolError(f"id 0x{arbitration_id:X} addresses motor 0")
    return frame


def _reply_frame(arbitration_id: int, what: str) -> FrameId:
    frame = parse_id(arbitration_id)
    if frame.is_command or frame.one_to_many or frame.mit:
        raise ProtocolError(f"id 0x{arbitration_id:X} is not a {what}")
    _check_motor_id(frame.sender, broadcast=False)
    return frame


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


def _fault_byte(fault: object) -> int:
    if isinstance(fault, int) and 0 <= fault <= 0xFF:
        return fault
    raise ProtocolError(f"fault={fault!r} is not a byte")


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
            body.append(_fault_byte(state.mode_code))
        else:
            body.append(table.mode_code(state.mode))
    body.append(_fault_byte(state.fault))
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


# ---------------------------------------------------------------------------------------------------------
# System commands (int16 ids; a state request may use any data type: the reply uses the same one)

@dataclass(frozen=True)
class StateRequest:
    query: Query


@dataclass(frozen=True)
class VersionQuery:
    item: VersionItem


@dataclass(frozen=True)
class Reboot:
    pass


@dataclass(frozen=True)
class SaveSettings:
    pass


@dataclass(frozen=True)
class SetZero:
    """The present position becomes zero."""


@dataclass(frozen=True)
class ChangeId:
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
class MotorModel:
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


def decode_model_reply(arbitration_id: int, data: bytes) -> tuple[int, MotorModel]:
    """A model reply: the motor id and the model it reports."""
    frame = _reply_frame(arbitration_id, "model reply")
    data = bytes(data)
    if len(data) < 2 or data[0] != _MODEL_REPLY:
        raise ProtocolError(f"not a model reply: {data.hex(' ')}")
    if not 0 < data[1] <= _MAX_MODEL_BYTES:
        raise ProtocolError(f"model reply length byte {data[1]} outside 1..{_MAX_MODEL_BYTES}: {data.hex(' ')}")
    _check_length("model reply", data, 2 + data[1])
    return frame.sender, MotorModel(data[2:2 + data[1]])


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
    return reply_id(motor_id, DataType.INT16), bytes([_ACKNOWLEDGEMENT, _fault_byte(result)])


def decode_acknowledgement(arbitration_id: int, data: bytes) -> Acknowledgement:
    """A motor's acknowledgement of a system command: its id and result code."""
    frame = _reply_frame(arbitration_id, "acknowledgement")
    data = bytes(data)
    if data[:1] != bytes([_ACKNOWLEDGEMENT]):
        raise ProtocolError(f"not an acknowledgement: {data.hex(' ')}")
    _check_length("acknowledgement", data, _ACKNOWLEDGEMENT_SIZE)
    return Acknowledgement(frame.sender, data[1])


# The older protocol's firmware version query (new_协议.txt, SDK 3.3.6 read_motor_version_int16): sent only
# to motors that gave no answer to this protocol's queries, so that one running it is named, not "silent".
_OLDER_INT16_PREFIX = 0x08000
_OLDER_VERSION_QUERY = bytes([0x15, _PACKED_MARKER, _PACKED_KIND[VersionItem.FIRMWARE]])


def encode_older_version_query(motor_id: int) -> tuple[int, bytes]:
    """The older protocol's version query, which only a motor running that firmware answers."""
    return _OLDER_INT16_PREFIX | _check_motor_id(motor_id, broadcast=False), _OLDER_VERSION_QUERY


def older_version_answer(arbitration_id: int, data: bytes) -> tuple[int, Version] | None:
    """``(sender, version)`` when a frame looks like the older protocol's version answer (the packed layout on
    any id whose bits 14:8 name the sender, as that SDK's parser reads them); None otherwise."""
    data = bytes(data)
    if len(data) != _PACKED_SIZE or data[1:3] != _OLDER_VERSION_QUERY[1:]:
        return None
    sender = arbitration_id >> _SENDER_SHIFT & _SEVEN_BITS
    if not 1 <= sender <= MAX_MOTOR_ID:
        return None
    return sender, _packed_version(data)


def older_version_query_target(arbitration_id: int, data: bytes) -> int | None:
    """Motor side, for the mock's older-firmware motor: the motor an older version query addresses, or None."""
    if arbitration_id & ~_SEVEN_BITS != _OLDER_INT16_PREFIX or bytes(data) != _OLDER_VERSION_QUERY:
        return None
    return arbitration_id & _SEVEN_BITS or None


def encode_older_version_answer(motor_id: int, version: Version) -> tuple[int, bytes]:
    """Motor side, for the mock's older-firmware motor: the packed layout on ``motor << 8`` (moteus style)."""
    _, body = encode_version_reply(motor_id, VersionItem.FIRMWARE, version, VersionLayout.PACKED)
    return _check_motor_id(motor_id, broadcast=False) << _SENDER_SHIFT, body


# ---------------------------------------------------------------------------------------------------------
# Classic-CAN MIT frame: 8 bytes, each field offset-encoded over its range (motor_can_f446)

# (field, quantity, bits, half range in wire units); raw = (value + half) * 2**bits / (2 * half)
_CLASSIC_MIT_FIELDS = (
    ("position", _P, 16, 3.2768),
    ("velocity", _V, 12, 10.0),
    ("torque", _T, 12, 100.0),
    ("kp", _Quantity.GAIN, 12, 800.0),
    ("kd", _Quantity.GAIN, 12, 200.0),
)
CLASSIC_MIT_REPLY_QUERY = Query.CLASSIC_STATE
_DEFAULT_TABLE = FIRMWARE_TABLES["hightorque-v0.3.3"]


def _offset_encode(name: str, value: float, quantity: _Quantity, bits: int, half: float,
                   table: FirmwareTable) -> int:
    in_wire_units = _finite(name, value) * _wire_units_per_si(quantity, table)
    raw = round((in_wire_units + half) * (1 << bits) / (2 * half))
    if not 0 <= raw < 1 << bits:
        top = (half - 2 * half / (1 << bits)) / _wire_units_per_si(quantity, table)
        bottom = -half / _wire_units_per_si(quantity, table)
        raise ProtocolError(f"{name}={value!r} outside the CAN-MIT range [{bottom:.6g}, {top:.6g}] "
                            f"{quantity.value}")
    return raw


def encode_classic_mit(
    motor_id: int, position: float, velocity: float, torque: float, kp: float, kd: float,
    *, table: FirmwareTable = _DEFAULT_TABLE,
) -> tuple[int, bytes]:
    """The 8-byte CAN-MIT frame (id 0x58000 | motor); SI inputs like MotorCommand."""
    arbitration_id = send_id(motor_id, DataType.INT16, mit=True)
    values = {"position": position, "velocity": velocity, "torque": torque, "kp": kp, "kd": kd}
    pos, vel, tqe, kp_raw, kd_raw = (_offset_encode(name, values[name], quantity, bits, half, table)
                                     for name, quantity, bits, half in _CLASSIC_MIT_FIELDS)
    payload = bytes([
        pos & 0xFF, pos >> 8,
        vel & 0xFF, vel >> 8 | (tqe & 0x0F) << 4, tqe >> 4,
        kp_raw & 0xFF, kp_raw >> 8 | (kd_raw & 0x0F) << 4, kd_raw >> 4,
    ])
    return arbitration_id, payload


def decode_classic_mit(
    arbitration_id: int, data: bytes, *, table: FirmwareTable = _DEFAULT_TABLE
) -> tuple[int, MotorCommand]:
    """Motor side: ``(motor id or 0x7F, MIT command)``; answer with CLASSIC_MIT_REPLY_QUERY."""
    frame = _single_command_id(arbitration_id, "CAN-MIT frame", mit=True)
    if frame.dtype is not DataType.INT16:
        raise ProtocolError(f"CAN-MIT frames are int16, id 0x{arbitration_id:X} says {frame.dtype.name}")
    b = bytes(data)
    _check_length("CAN-MIT frame", b, 8)
    raws = (b[0] | b[1] << 8, b[2] | (b[3] & 0x0F) << 8, b[3] >> 4 | b[4] << 4,
            b[5] | (b[6] & 0x0F) << 8, b[6] >> 4 | b[7] << 4)
    values = {name: (raw * 2 * half / (1 << bits) - half) / _wire_units_per_si(quantity, table)
              for (name, quantity, bits, half), raw in zip(_CLASSIC_MIT_FIELDS, raws, strict=True)}
    return frame.target, MotorCommand(Mode.MIT, **values)


# ---------------------------------------------------------------------------------------------------------
# Dispatch

class FrameKind(enum.Enum):
    MOTOR_COMMAND = "motor_command"  # decode_command
    SYSTEM_COMMAND = "system_command"  # decode_system_command
    CLASSIC_MIT = "classic_mit"  # decode_classic_mit
    MIT_MANY = "mit_many"  # decode_mit_many
    ENABLE_MANY = "enable_many"  # decode_enable_many
    STATE_REPLY = "state_reply"  # decode_reply
    VERSION_REPLY = "version_reply"  # decode_version_reply
    MODEL_REPLY = "model_reply"  # decode_model_reply
    ACKNOWLEDGEMENT = "acknowledgement"  # decode_acknowledgement


def frame_kind(arbitration_id: int, data: bytes) -> FrameKind:
    """Which decoder a frame needs; ProtocolError for ids outside the motor layout (the IMU frame, too)."""
    frame = parse_id(arbitration_id)
    if frame.is_command:
        if frame.mit:
            return FrameKind.CLASSIC_MIT
        if frame.one_to_many:
            block = arbitration_id & 0xFF
            if _MIT_MANY_FIRST_BLOCK <= block < _MIT_MANY_FIRST_BLOCK + MANY_MAX_MOTOR_ID // _MIT_MANY_SLOTS:
                return FrameKind.MIT_MANY
            if block in {action.value for action in ManyAction}:
                return FrameKind.ENABLE_MANY
            raise ProtocolError(f"one-to-many block 0x{block:02X} is not supported")
        is_system = len(data) > 0 and data[0] in _SYSTEM_LEAD_BYTES
        return FrameKind.SYSTEM_COMMAND if is_system else FrameKind.MOTOR_COMMAND
    packed = len(data) == _PACKED_SIZE and data[1] == _PACKED_MARKER
    if packed or (len(data) > 0 and data[0] in _VERSION_ITEM_BYTES):
        return FrameKind.VERSION_REPLY
    if data[:1] == bytes([_MODEL_REPLY]):
        return FrameKind.MODEL_REPLY
    if data[:1] == bytes([_ACKNOWLEDGEMENT]):
        return FrameKind.ACKNOWLEDGEMENT
    return FrameKind.STATE_REPLY
