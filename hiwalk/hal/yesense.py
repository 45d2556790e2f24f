"""Parser for the real robot's Yesense IMU: binary output on USB serial, 460800 baud.

Frame (little-endian)::

    0x59 0x53 | TID u16 | payload length u8 | payload | CK1 CK2

The payload is a run of items ``[id u8, length u8, data]``; those used here hold int32 values whose LSB
is 1e-6 of the unit:

    0x10 (12 bytes) acceleration x, y, z         m/s²
    0x20 (12 bytes) angular velocity x, y, z     deg/s
    0x40 (12 bytes) Euler angles pitch, roll, yaw  deg
    0x41 (16 bytes) quaternion q0 (w), q1, q2, q3
    0x51 (4 bytes)  sample timestamp, uint32     µs

Other items are skipped by their length byte. Checksum over TID..payload end: ``CK1 = Σ byte``,
``CK2 = Σ CK1`` (both mod 256, a Fletcher-16 variant), sent CK1 first.

Assumptions (Yesense's public decoder sources, not checked on our unit): acceleration is specific force in
m/s²; the quaternion is scalar-first; Euler angles are Z-Y-X (yaw, then pitch, then roll) and are used only
when a frame has no quaternion; 0x51 is a free-running µs counter (``timestamp_us`` is 0 without it). Axes
are the sensor's own: the mounting rotation belongs to the robot configuration. ``sequence`` is the TID.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable, Sequence
from types import TracebackType

from hiwalk.hal.imu_frames import ImuSample

BAUDRATE = 460800
_HEADER = b"\x59\x53"
_PREAMBLE_SIZE = 5  # header, TID, payload length
_CHECKSUM_SIZE = 2
MAX_FRAME_SIZE = _PREAMBLE_SIZE + 255 + _CHECKSUM_SIZE

_ACCEL = 0x10
_GYRO = 0x20
_EULER = 0x40
_QUATERNION = 0x41
_SAMPLE_TIMESTAMP = 0x51
_ITEM_SIZES = {_ACCEL: 12, _GYRO: 12, _EULER: 12, _QUATERNION: 16, _SAMPLE_TIMESTAMP: 4}
_LSB = 1e-6


def _checksum(body: bytes) -> bytes:
    ck1 = ck2 = 0
    for byte in body:
        ck1 = (ck1 + byte) & 0xFF
        ck2 = (ck2 + ck1) & 0xFF
    return bytes((ck1, ck2))


def _scaled(data: bytes) -> tuple[float, ...]:
    return tuple(raw * _LSB for raw in struct.unpack(f"<{len(data) // 4}i", data))


def _quaternion_from_euler(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def _items(payload: bytes) -> dict[int, bytes] | None:
    """The payload's items by id, or None when an item overruns the payload or has the wrong size."""
    items: dict[int, bytes] = {}
    position = 0
    while position < len(payload):
        if position + 2 > len(payload):
            return None
        item_id, size = payload[position], payload[position + 1]
        data = payload[position + 2:position + 2 + size]
        if len(data) != size or _ITEM_SIZES.get(item_id, size) != size:
            return None
        items[item_id] = data
        position += 2 + size
    return items


def _sample(tid: int, items: dict[int, bytes]) -> ImuSample | None:
    if _ACCEL not in items or _GYRO not in items:
        return None
    if _QUATERNION in items:
        quaternion = _scaled(items[_QUATERNION])
    elif _EULER in items:
        pitch, roll, yaw = (math.radians(angle) for angle in _scaled(items[_EULER]))
        quaternion = _quaternion_from_euler(roll, pitch, yaw)
    else:
        return None
    gyro = tuple(math.radians(rate) for rate in _scaled(items[_GYRO]))
    timestamp = struct.unpack("<I", items[_SAMPLE_TIMESTAMP])[0] if _SAMPLE_TIMESTAMP in items else 0
    return ImuSample(quaternion, gyro, _scaled(items[_ACCEL]), sequence=tid, timestamp_us=timestamp)


class YesenseParser:
    """Incremental parser: feed it whatever the port delivered, get the complete samples back.

    It resynchronises on the next header after garbage or a corrupt frame, and never holds more than one
    partial frame (``MAX_FRAME_SIZE`` bytes) between calls.
    """

    def __init__(self) -> None:
        self._buffer = bytearray()
        self.errors = 0  # frames dropped for a bad checksum or malformed items
        self.incomplete = 0  # valid frames without acceleration, angular velocity or attitude
        self.discarded_bytes = 0  # bytes skipped while looking for a header

    @property
    def buffered(self) -> int:
        return len(self._buffer)

    def _discard(self, count: int) -> None:
        del self._buffer[:count]
        self.discarded_bytes += count

    def feed(self, data: bytes) -> list[ImuSample]:
        self._buffer += data
        samples: list[ImuSample] = []
        while True:
            start = self._buffer.find(_HEADER)
            if start < 0:
                # A trailing 0x59 may be the first half of a header split across reads.
                self._discard(len(self._buffer) - (1 if self._buffer.endswith(_HEADER[:1]) else 0))
                return samples
            self._discard(start)
            if len(self._buffer) < _PREAMBLE_SIZE:
                return samples
            frame_size = _PREAMBLE_SIZE + self._buffer[4] + _CHECKSUM_SIZE
            if len(self._buffer) < frame_size:
                return samples
            frame = bytes(self._buffer[:frame_size])
            if _checksum(frame[2:-_CHECKSUM_SIZE]) != frame[-_CHECKSUM_SIZE:]:
                # Corrupt, or a header pattern inside noise: resynchronise one byte further on.
                self.errors += 1
                self._discard(1)
                continue
            del self._buffer[:frame_size]
            items = _items(frame[_PREAMBLE_SIZE:-_CHECKSUM_SIZE])
            if items is None:
                self.errors += 1
                continue
            sample = _sample(struct.unpack_from("<H", frame, 2)[0], items)
            if sample is None:
                self.incomplete += 1
            else:
                samples.append(sample)


def build_yesense_frame(
    tid: int,
    *,
    accel: Sequence[float] | None = None,
    gyro_dps: Sequence[float] | None = None,
    euler_deg: Sequence[float] | None = None,
    quaternion: Sequence[float] | None = None,
    timestamp_us: int | None = None,
    extra_items: Iterable[tuple[int, bytes]] = (),
) -> bytes:
    """One frame as the sensor sends it, in the sensor's units (m/s², deg/s, deg as pitch, roll, yaw)."""
    payload = bytearray()
    vectors = ((_ACCEL, accel), (_GYRO, gyro_dps), (_EULER, euler_deg), (_QUATERNION, quaternion))
    for item_id, values in vectors:
        if values is not None:
            if 4 * len(values) != _ITEM_SIZES[item_id]:
                raise ValueError(f"item 0x{item_id:02X} holds {_ITEM_SIZES[item_id] // 4} values")
            payload += bytes([item_id, 4 * len(values)])
            payload += struct.pack(f"<{len(values)}i", *(round(value / _LSB) for value in values))
    if timestamp_us is not None:
        payload += bytes([_SAMPLE_TIMESTAMP, 4]) + struct.pack("<I", timestamp_us)
    for item_id, data in extra_items:
        payload += bytes([item_id, len(data)]) + data
    if len(payload) > 255:
        raise ValueError(f"payload of {len(payload)} bytes does not fit the length byte")
    body = struct.pack("<HB", tid, len(payload)) + payload
    return _HEADER + body + _checksum(body)


class YesenseSerial:
    """Reads samples from a Yesense unit; ``port`` is a device path or a pyserial URL (``loop://``)."""

    def __init__(self, port: str, *, baudrate: int = BAUDRATE, timeout_s: float = 0.01) -> None:
        try:
            import serial  # pyserial, optional: only the real robot needs it
        except ImportError as error:
            raise ImportError("YesenseSerial needs pyserial (pip install pyserial)") from error
        self.port = serial.serial_for_url(port, baudrate=baudrate, timeout=timeout_s)
        self.parser = YesenseParser()

    def read(self) -> list[ImuSample]:
        """The samples completed by what arrived since the last call; waits up to timeout_s for data."""
        return self.parser.feed(self.port.read(max(1, self.port.in_waiting)))

    def close(self) -> None:
        self.port.close()

    def __enter__(self) -> YesenseSerial:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, error: BaseException | None, trace: TracebackType | None
    ) -> None:
        self.close()
