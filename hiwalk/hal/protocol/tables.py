"""The protocol's tables: data types, modes, queries, faults, versions and each firmware release's codes, the
facts every frame family reads (no frame is built here)."""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any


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
        return self._code(self.mode_codes, mode, "mode")

    def mode_for(self, code: int) -> Mode:
        return self._named(self._mode_by_code, code, "mode")

    def reported_mode(self, code: int) -> Mode:
        """The mode a reply's mode byte names; UNKNOWN for a byte the table lacks (never an error)."""
        return self._mode_by_code.get(code, Mode.UNKNOWN)

    def query_code(self, query: Query) -> int:
        return self._code(self.query_codes, query, "query")

    def query_for(self, code: int) -> Query:
        return self._named(self._query_by_code, code, "query")

    def _code(self, codes: Mapping[Any, int], key: Mode | Query, what: str) -> int:
        code = codes.get(key)
        if code is None:
            raise ProtocolError(f"firmware {self.name!r} has no code for {what} {key!r}")
        return code

    def _named(self, by_code: Mapping[int, Any], code: int, what: str) -> Any:
        named = by_code.get(code)
        if named is None:
            raise ProtocolError(f"firmware {self.name!r}: unknown {what} code 0x{code:02X}")
        return named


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
