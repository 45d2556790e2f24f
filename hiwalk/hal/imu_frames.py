"""The IMU frame the MuJoCo mock robot publishes on its CAN bus, so the whole stack runs over one bus.

The real robot's IMU (a Yesense unit) is on USB serial, see yesense.py; both produce ``ImuSample``.
One CAN-FD frame, extended id ``IMU_FRAME_ID``, 48 bytes, little-endian (docs/imu-can-frame.md):

    0..15   quaternion w, x, y, z   float32, orientation of the IMU (body) frame in the world frame
    16..27  gyro x, y, z            float32, rad/s, body frame
    28..39  accelerometer x, y, z   float32, m/s², body frame, specific force (+9.81 on z at rest)
    40..43  sequence                uint32, +1 per sample, wraps to 0 after 2**32 - 1
    44..47  timestamp               uint32, µs of sample time, wraps after 2**32 µs (71.6 min)

The id sets bit 19, which the HighTorque motor layout reserves as zero: no motor frame can collide with it,
motor decoders refuse it, and it sorts after (lower priority than) every motor frame.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable
from dataclasses import dataclass

from hiwalk.hal.protocol import ProtocolError

IMU_FRAME_ID = 0x0008_0000
IMU_FRAME_SIZE = 48
_LAYOUT = struct.Struct("<10f2I")
_FLOAT_NAMES = ("qw", "qx", "qy", "qz", "gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z")
_FLOAT32_MAX = struct.unpack("<f", b"\xff\xff\x7f\x7f")[0]
_U32_LIMIT = 1 << 32


def _floats(name: str, values: Iterable[float], size: int) -> tuple[float, ...]:
    result = tuple(float(value) for value in values)
    if len(result) != size:
        raise ValueError(f"{name} needs {size} values, got {len(result)}")
    return result


@dataclass(frozen=True)
class ImuSample:
    """One IMU reading in SI units; vectors are tuples (numpy arrays are accepted and converted)."""

    quaternion: tuple[float, float, float, float]  # w, x, y, z
    gyro: tuple[float, float, float]  # rad/s, body frame
    accel: tuple[float, float, float]  # m/s², body frame, specific force
    sequence: int
    timestamp_us: int

    def __post_init__(self) -> None:
        object.__setattr__(self, "quaternion", _floats("quaternion", self.quaternion, 4))
        object.__setattr__(self, "gyro", _floats("gyro", self.gyro, 3))
        object.__setattr__(self, "accel", _floats("accel", self.accel, 3))


def encode_imu_frame(sample: ImuSample) -> tuple[int, bytes]:
    """``(IMU_FRAME_ID, 48 bytes)``; the publisher wraps sequence and timestamp to 32 bits itself."""
    floats = (*sample.quaternion, *sample.gyro, *sample.accel)
    for name, value in zip(_FLOAT_NAMES, floats, strict=True):
        if not math.isfinite(value) or abs(value) > _FLOAT32_MAX:
            raise ProtocolError(f"IMU {name}={value!r} is not a finite float32")
    for name, value in (("sequence", sample.sequence), ("timestamp_us", sample.timestamp_us)):
        if not isinstance(value, int) or not 0 <= value < _U32_LIMIT:
            raise ProtocolError(f"IMU {name}={value!r} outside 0..2**32-1")
    return IMU_FRAME_ID, _LAYOUT.pack(*floats, sample.sequence, sample.timestamp_us)


def decode_imu_frame(arbitration_id: int, data: bytes) -> ImuSample:
    """One IMU frame (the layout in docs/imu-can-frame.md) as a sample; ProtocolError if it is not one."""
    if arbitration_id != IMU_FRAME_ID:
        raise ProtocolError(f"id 0x{arbitration_id:X} is not the IMU frame (0x{IMU_FRAME_ID:X})")
    if len(data) != IMU_FRAME_SIZE:
        raise ProtocolError(f"IMU frame: {len(data)} bytes, expected {IMU_FRAME_SIZE}")
    *floats, sequence, timestamp_us = _LAYOUT.unpack(bytes(data))
    for name, value in zip(_FLOAT_NAMES, floats, strict=True):
        if not math.isfinite(value):
            raise ProtocolError(f"IMU frame: {name} is {value}")
    return ImuSample(tuple(floats[0:4]), tuple(floats[4:7]), tuple(floats[7:10]), sequence, timestamp_us)
