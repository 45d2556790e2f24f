"""The classic-CAN MIT frame (motor_can_f446's firmware, 8 bytes, each field offset-encoded over its range),
outside the protocol the deploy stack speaks: the mock reads it, and `encode_classic_mit` exists for the tests
that speak classic firmware to the mock."""

from __future__ import annotations

from hiwalk.hal.protocol.motor import _P, _T, _V, MotorCommand
from hiwalk.hal.protocol.tables import FIRMWARE_TABLES, DataType, FirmwareTable, Mode, ProtocolError, Query
from hiwalk.hal.protocol.wire import (
    _check_length,
    _finite,
    _Quantity,
    _single_command_id,
    _wire_units_per_si,
    send_id,
)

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
