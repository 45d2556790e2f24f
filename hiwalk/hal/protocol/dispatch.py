"""Which decoder a frame needs, from its id and first bytes (for the bus, the identification and the mock)."""

from __future__ import annotations

import enum

from hiwalk.hal.protocol.motor import _MIT_MANY_FIRST_BLOCK, _MIT_MANY_SLOTS, MANY_MAX_MOTOR_ID, ManyAction
from hiwalk.hal.protocol.system import _ACKNOWLEDGEMENT, _MODEL_REPLY, _PACKED_MARKER, _PACKED_SIZE, _VERSION_ITEM_BYTES
from hiwalk.hal.protocol.tables import _SYSTEM_LEAD_BYTES, ProtocolError
from hiwalk.hal.protocol.wire import parse_id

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
