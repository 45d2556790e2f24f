"""The older HighTorque protocol (SDK 3.3.6, ``new_协议.txt``), which the deploy stack does not speak: its version
query, sent only to motors that answer nothing else so that one running it is named and refused, and the mock's
side of it for a motor that runs that firmware."""

from __future__ import annotations

from hiwalk.hal.protocol.system import (
    _PACKED_KIND,
    _PACKED_MARKER,
    _PACKED_SIZE,
    VersionLayout,
    _packed_version,
    encode_version_reply,
)
from hiwalk.hal.protocol.tables import Version, VersionItem
from hiwalk.hal.protocol.wire import _SENDER_SHIFT, _SEVEN_BITS, MAX_MOTOR_ID, _check_motor_id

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
