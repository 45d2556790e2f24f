"""The wire: quantities and their one scale table, the word converter between SI values and wire numbers,
CAN-FD lengths and the 29-bit arbitration ids, shared by every frame family."""

from __future__ import annotations

import enum
import functools
import math
import numbers
import struct
from collections.abc import Sequence
from dataclasses import dataclass

from hiwalk.hal.protocol.tables import DataType, FirmwareTable, ProtocolError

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


_Layout = tuple[tuple[str | None, _Quantity], ...]  # (field name or None for an ignored word, quantity)


def _on_wire(values: Sequence[float], scales: Sequence[tuple[float, float]], wire: _Wire) -> list | None:
    """The numbers SI values put on the wire, each times its (scale, wire units per SI unit); None when one
    does not fit (nan, inf, out of range, or the most negative integer: the firmware's 'unset' marker, so the
    range is symmetric)."""
    on_wire = [value * units * scale for value, (scale, units) in zip(values, scales, strict=True)]
    if wire.is_float:
        return on_wire if all(abs(number) <= _FLOAT32_MAX for number in on_wire) else None  # nan, inf are not
    try:
        raw = [round(number) for number in on_wire]
    except (ValueError, OverflowError):  # nan, inf (a finite value can overflow once scaled)
        return None
    return raw if all(-wire.largest <= number <= wire.largest for number in raw) else None


@dataclass(frozen=True)
class _Words:
    """The word converter: a layout's words on one wire type, compiled from the tables once (one struct for all
    of them and each word's (scale, wire units per SI unit)). A frame of plain floats packs in one go; any other
    value, and any value that does not fit, goes word by word through the same arithmetic, which names the
    first word it refuses."""

    layout: _Layout
    wire: _Wire
    table: FirmwareTable
    format: struct.Struct
    scales: tuple[tuple[float, float], ...]
    scaled: tuple[tuple[int, str], ...]  # (word index, field name) of the named scaled words
    counts: tuple[tuple[int, str], ...]  # (word index, field name) of the named counts
    has_count: bool

    def pack(self, names: Sequence[str], values: Sequence[object]) -> bytes:
        if not self.has_count and all(type(value) is float for value in values):
            numbers = _on_wire(values, self.scales, self.wire)  # type: ignore[arg-type]
            if numbers is not None:
                return self.format.pack(*numbers)
        return self.format.pack(*(self._word(index, name, value)
                                  for index, (name, value) in enumerate(zip(names, values, strict=True))))

    def _word(self, index: int, name: str, value: object) -> float | int:
        quantity = self.layout[index][1]
        if quantity is _Quantity.COUNT:
            if not isinstance(value, int) or not 0 <= value < 1 << (8 * self.wire.size):
                raise ProtocolError(f"{name}={value!r} is not an unsigned {8 * self.wire.size}-bit integer")
            return value
        si = _finite(name, value)
        number = _on_wire([si], self.scales[index:index + 1], self.wire)
        if number is not None:
            return number[0]
        if self.wire.is_float:
            raise ProtocolError(f"{name}={si!r} {quantity.value} overflows float32")
        scale, units = self.scales[index]
        limit = self.wire.largest / scale / units
        raise ProtocolError(f"{name}={si!r} does not fit {self.wire.name}: range ±{limit:.7g} {quantity.value}")

    def unpack(self, data: bytes, offset: int) -> dict[str, float]:
        raw = self.format.unpack_from(data, offset)
        marked = [index for index, _ in self.scaled
                  if (not math.isfinite(raw[index]) if self.wire.is_float else raw[index] == self.wire.unset)]
        if marked:
            name = self.layout[marked[0]][0]
            raise ProtocolError(f"{name} holds the firmware's 'unset' marker ({raw[marked[0]]!r})")
        values: dict[str, float] = {name: raw[index] for index, name in self.counts}
        values.update({name: raw[index] / self.scales[index][0] / self.scales[index][1]
                       for index, name in self.scaled})
        return values


def _compile(layout: _Layout, wire: _Wire, table: FirmwareTable) -> _Words:
    codes = "".join(wire.unsigned if quantity is _Quantity.COUNT else wire.signed for _, quantity in layout)
    scales = tuple((1.0, 1.0) if quantity is _Quantity.COUNT
                   else (_SCALE[quantity][wire], _wire_units_per_si(quantity, table))
                   for _, quantity in layout)
    scaled = tuple((i, name) for i, (name, quantity) in enumerate(layout)
                   if name is not None and quantity is not _Quantity.COUNT)
    counts = tuple((i, name) for i, (name, quantity) in enumerate(layout)
                   if name is not None and quantity is _Quantity.COUNT)
    has_count = any(quantity is _Quantity.COUNT for _, quantity in layout)
    return _Words(layout, wire, table, struct.Struct("<" + codes), scales, scaled, counts, has_count)


_COMPILED: dict[tuple[int, int, int], _Words] = {}


def _words(layout: _Layout, wire: _Wire, table: FirmwareTable) -> _Words:
    """The compiled words, memoised by identity (hashing the layout's enums costs more than packing it): an
    entry holds its layout, wire and table, so no id it is filed under can be reused while it exists."""
    key = (id(layout), id(wire), id(table))
    words = _COMPILED.get(key)
    if words is None:
        words = _COMPILED[key] = _compile(layout, wire, table)
    return words


def _pack(name: str, value: object, quantity: _Quantity, wire: _Wire, table: FirmwareTable) -> bytes:
    """One word on its own: what a compiled layout's bytes must equal word by word."""
    return _compile(((name, quantity),), wire, table).pack([name], [value])


def _unpack(layout: _Layout, wire: _Wire, data: bytes, offset: int, table: FirmwareTable) -> dict[str, float]:
    """A layout read word by word: what a compiled layout's values must equal."""
    struct.unpack_from("<" + wire.signed * len(layout), data, offset)  # the whole layout must be there
    values: dict[str, float] = {}
    for index, word in enumerate(layout):
        values.update(_compile((word,), wire, table).unpack(data, offset + index * wire.size))
    return values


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


def _byte(name: str, value: object) -> int:
    """A header byte (a fault code, a mode code, an acknowledgement's result) as given, or ProtocolError."""
    if isinstance(value, int) and 0 <= value <= 0xFF:
        return value
    raise ProtocolError(f"{name}={value!r} is not a byte")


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
