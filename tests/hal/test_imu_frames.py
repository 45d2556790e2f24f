"""The mock robot's IMU CAN frame: layout, round trip and refusals."""

import contextlib
import math
import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hiwalk.hal.imu_frames import IMU_FRAME_ID, ImuSample, decode_imu_frame, encode_imu_frame
from hiwalk.hal.protocol import ProtocolError, parse_id

LEVEL_AT_REST = ImuSample((1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 9.81), 7, 1_000_000)


def test_documented_example_byte_for_byte():
    arbitration_id, data = encode_imu_frame(LEVEL_AT_REST)
    assert arbitration_id == 0x0008_0000
    assert data == bytes.fromhex(
        "0000803f 00000000 00000000 00000000"  # quaternion 1, 0, 0, 0
        "00000000 00000000 00000000"  # gyro
        "00000000 00000000 c3f51c41"  # accel 0, 0, 9.81
        "07000000 40420f00"  # sequence 7, timestamp 1 000 000 µs
    )


def test_field_order_quaternion_gyro_accel_sequence_timestamp():
    sample = ImuSample((0.5, -0.5, 0.25, -0.25), (1.0, 2.0, 3.0), (-4.0, -5.0, -6.0), 0xDEADBEEF, 123)
    *floats, sequence, timestamp = struct.unpack("<10f2I", encode_imu_frame(sample)[1])
    assert floats == [0.5, -0.5, 0.25, -0.25, 1.0, 2.0, 3.0, -4.0, -5.0, -6.0]
    assert (sequence, timestamp) == (0xDEADBEEF, 123)


float32s = st.floats(width=32, allow_nan=False, allow_infinity=False)


@settings(max_examples=300, deadline=None)
@given(values=st.lists(float32s, min_size=10, max_size=10), sequence=st.integers(0, 2**32 - 1),
       timestamp=st.integers(0, 2**32 - 1))
def test_round_trip_is_exact_for_float32_values(values, sequence, timestamp):
    sample = ImuSample(tuple(values[:4]), tuple(values[4:7]), tuple(values[7:]), sequence, timestamp)
    assert decode_imu_frame(*encode_imu_frame(sample)) == sample


def test_decoded_values_are_float32_rounded():
    sample = ImuSample((1.0, 0.0, 0.0, 0.0), (0.1, 0.0, 0.0), (0.0, 0.0, 9.81), 0, 0)
    decoded = decode_imu_frame(*encode_imu_frame(sample))
    assert decoded.gyro[0] == struct.unpack("<f", struct.pack("<f", 0.1))[0] != 0.1


def test_imu_id_cannot_collide_with_motor_frames():
    with pytest.raises(ProtocolError):
        parse_id(IMU_FRAME_ID)
    assert IMU_FRAME_ID > (1 << 19) - 1  # above every motor id: lower arbitration priority


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, 1e39])
@pytest.mark.parametrize("index", range(10))
def test_non_finite_or_oversized_values_are_refused(index, bad):
    values = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 9.81]
    values[index] = bad
    sample = ImuSample(tuple(values[:4]), tuple(values[4:7]), tuple(values[7:]), 0, 0)
    with pytest.raises(ProtocolError, match="finite float32"):
        encode_imu_frame(sample)


@pytest.mark.parametrize(("sequence", "timestamp"), [(-1, 0), (2**32, 0), (0, -1), (0, 2**32), (0, 1.5)])
def test_counters_outside_u32_are_refused_not_wrapped(sequence, timestamp):
    sample = ImuSample((1, 0, 0, 0), (0, 0, 0), (0, 0, 0), sequence, timestamp)
    with pytest.raises(ProtocolError, match="2\\*\\*32"):
        encode_imu_frame(sample)


def test_decoder_refuses_other_ids_lengths_and_non_finite_values():
    _, data = encode_imu_frame(LEVEL_AT_REST)
    with pytest.raises(ProtocolError, match="not the IMU frame"):
        decode_imu_frame(0x18001, data)
    for size in (47, 49, 64):
        with pytest.raises(ProtocolError, match="expected 48"):
            decode_imu_frame(IMU_FRAME_ID, (data + bytes(16))[:size])
    with pytest.raises(ProtocolError, match="gyro_y is nan"):
        decode_imu_frame(IMU_FRAME_ID, data[:20] + struct.pack("<f", math.nan) + data[24:])


def test_sample_accepts_numpy_arrays_and_keeps_tuples():
    sample = ImuSample(np.array([1.0, 0, 0, 0]), np.zeros(3), np.array([0, 0, 9.81]), 1, 2)
    assert sample.quaternion == (1.0, 0.0, 0.0, 0.0) and isinstance(sample.accel, tuple)
    assert sample == ImuSample((1, 0, 0, 0), (0, 0, 0), (0, 0, 9.81), 1, 2)
    with pytest.raises(ValueError, match="gyro needs 3"):
        ImuSample((1, 0, 0, 0), (0, 0), (0, 0, 0), 0, 0)


@settings(max_examples=500, deadline=None)
@given(arbitration_id=st.one_of(st.just(IMU_FRAME_ID), st.integers(0, 2**29 - 1)),
       data=st.one_of(st.binary(max_size=64), st.binary(min_size=48, max_size=48)))
def test_decoder_raises_nothing_but_protocol_error(arbitration_id, data):
    with contextlib.suppress(ProtocolError):
        decode_imu_frame(arbitration_id, data)
