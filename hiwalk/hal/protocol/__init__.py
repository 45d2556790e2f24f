"""HighTorque motor CAN protocol (firmware >= v0.3.3) as pure, table-driven encode/decode functions.

One module a layer: `tables` (modes, queries, faults, each firmware's codes), `wire` (the scale table, the word
converter, CAN-FD lengths, arbitration ids), `motor` (command, state reply, one-to-many), `system` (system
commands, identification replies, acknowledgements), `legacy` (the older protocol's version query),
`classic_mit` (the classic-CAN MIT frame), `dispatch` (`frame_kind`). This package re-exports their names;
`__all__` below sorts them into the host side (what the bus sends and reads), the motor side (what the mock
reads and answers) and the legacy frames.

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

from hiwalk.hal.protocol.classic_mit import CLASSIC_MIT_REPLY_QUERY, decode_classic_mit, encode_classic_mit
from hiwalk.hal.protocol.dispatch import FrameKind, frame_kind
from hiwalk.hal.protocol.legacy import (
    encode_older_version_answer,
    encode_older_version_query,
    older_version_answer,
    older_version_query_target,
)
from hiwalk.hal.protocol.motor import (
    _COMMAND_LAYOUT,
    _REPLY_LAYOUT,
    MANY_MAX_MOTOR_ID,
    ManyAction,
    MotorCommand,
    MotorState,
    decode_command,
    decode_enable_many,
    decode_mit_many,
    decode_reply,
    encode_command,
    encode_enable_many,
    encode_mit_many,
    encode_reply,
)
from hiwalk.hal.protocol.system import (
    Acknowledgement,
    ChangeId,
    CommandTimeout,
    PeriodicReply,
    Reboot,
    ReportedModel,
    SaveSettings,
    SetZero,
    StateRequest,
    SystemCommand,
    VersionLayout,
    VersionQuery,
    VersionReply,
    decode_acknowledgement,
    decode_model_reply,
    decode_system_command,
    decode_version_reply,
    encode_acknowledgement,
    encode_model_reply,
    encode_system_command,
    encode_version_reply,
)
from hiwalk.hal.protocol.tables import (
    COMMAND_TIMEOUT_MS,
    FIRMWARE_TABLES,
    REPORTED_ONLY_MODES,
    DataType,
    Fault,
    FirmwareTable,
    Mode,
    ProtocolError,
    Query,
    Version,
    VersionItem,
    describe_fault,
    firmware_table,
)
from hiwalk.hal.protocol.wire import (
    _WIRE,
    BROADCAST_ID,
    FD_LENGTHS,
    MAX_MOTOR_ID,
    PAD_BYTE,
    FrameId,
    _pack,
    _unpack,
    _words,
    fd_length,
    parse_id,
    reply_id,
    send_id,
)

__all__ = [  # noqa: RUF022 (grouped by side, not sorted)
    # tables, ids and the frames' dataclasses
    "ProtocolError", "DataType", "Mode", "REPORTED_ONLY_MODES", "Query", "VersionItem", "Version", "Fault",
    "describe_fault", "FirmwareTable", "FIRMWARE_TABLES", "COMMAND_TIMEOUT_MS", "firmware_table", "FD_LENGTHS",
    "PAD_BYTE", "fd_length", "BROADCAST_ID", "MAX_MOTOR_ID", "send_id", "reply_id", "FrameId", "parse_id",
    "FrameKind", "frame_kind", "MotorCommand", "MotorState", "MANY_MAX_MOTOR_ID", "ManyAction", "StateRequest",
    "VersionQuery", "Reboot", "SaveSettings", "SetZero", "ChangeId", "CommandTimeout", "PeriodicReply",
    "SystemCommand", "VersionLayout", "VersionReply", "ReportedModel", "Acknowledgement",
    # host side: what the bus sends and reads
    "encode_command", "decode_reply", "encode_mit_many", "encode_enable_many", "encode_system_command",
    "decode_version_reply", "decode_model_reply", "decode_acknowledgement",
    # motor side: what a motor's firmware does with the host's frames (the mock's half)
    "decode_command", "encode_reply", "decode_mit_many", "decode_enable_many", "decode_system_command",
    "encode_version_reply", "encode_model_reply", "encode_acknowledgement",
    # legacy: frames outside the protocol the deploy stack speaks (legacy.py, classic_mit.py)
    "encode_older_version_query", "older_version_answer", "older_version_query_target",
    "encode_older_version_answer", "CLASSIC_MIT_REPLY_QUERY", "encode_classic_mit", "decode_classic_mit",
    # private, for the codec's tests: the layouts and the word converter
    "_COMMAND_LAYOUT", "_REPLY_LAYOUT", "_WIRE", "_words", "_pack", "_unpack",
]
