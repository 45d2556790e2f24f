"""Yesense serial parser: framing, checksum, resynchronisation and SI conversion."""

import math
import sys

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hiwalk.hal.yesense import MAX_FRAME_SIZE, YesenseParser, YesenseSerial, build_yesense_frame

SQRT_HALF = math.sqrt(0.5)


def sample_frame(tid: int, *, gyro_z_dps: float = 1.5) -> bytes:
    return build_yesense_frame(
        tid,
        accel=(0.125, -0.25, 9.80665),
        gyro_dps=(90.0, -45.0, gyro_z_dps),
        quaternion=(0.923880, 0.0, 0.0, 0.382683),
        timestamp_us=1_000_000 + tid,
    )


STREAM = sample_frame(1) + sample_frame(2, gyro_z_dps=-3.0) + sample_frame(65535)


def parse(*chunks: bytes) -> tuple[list, YesenseParser]:
    parser = YesenseParser()
    samples = [sample for chunk in chunks for sample in parser.feed(chunk)]
    return samples, parser


def test_checksum_and_framing_hand_computed():
    # Empty payload, TID 1: body 01 00 00 -> CK1 = 1, CK2 = 1 + 1 + 1 = 3
    assert build_yesense_frame(1) == bytes.fromhex("59 53 01 00 00 01 03")
    # TID 2, one 2-byte item 0x01 = D2 04: body 02 00 04 01 02 D2 04
    # CK1 running: 02 02 06 07 09 DB DF; CK2 = sum of those mod 256 = 0x2D4 -> D4
    assert build_yesense_frame(2, extra_items=[(0x01, bytes.fromhex("D2 04"))]) == bytes.fromhex(
        "59 53 02 00 04 01 02 D2 04 DF D4")


def test_values_come_out_in_si_with_tid_as_sequence():
    (sample,), parser = parse(sample_frame(7))
    assert sample.sequence == 7 and sample.timestamp_us == 1_000_007
    assert sample.gyro == pytest.approx((math.pi / 2, -math.pi / 4, math.radians(1.5)), abs=1e-9)
    assert sample.accel == pytest.approx((0.125, -0.25, 9.80665), abs=1e-6)
    assert sample.quaternion == pytest.approx((0.923880, 0.0, 0.0, 0.382683), abs=1e-6)
    assert (parser.errors, parser.incomplete, parser.discarded_bytes) == (0, 0, 0)


@pytest.mark.parametrize(("euler_deg", "quaternion"), [
    ((0.0, 0.0, 90.0), (SQRT_HALF, 0.0, 0.0, SQRT_HALF)),  # yaw only
    ((0.0, 90.0, 0.0), (SQRT_HALF, SQRT_HALF, 0.0, 0.0)),  # roll only
    ((30.0, 0.0, 0.0), (math.cos(math.radians(15)), 0.0, math.sin(math.radians(15)), 0.0)),  # pitch only
    ((0.0, 90.0, 90.0), (0.5, 0.5, 0.5, 0.5)),  # yaw then roll (Z-Y-X); X-Y-Z would give y = -0.5
])
def test_euler_only_frames_become_quaternions(euler_deg, quaternion):
    # Euler item order on the wire: pitch, roll, yaw.
    frame = build_yesense_frame(3, accel=(0, 0, 9.8), gyro_dps=(0, 0, 0), euler_deg=euler_deg)
    (sample,), _ = parse(frame)
    assert sample.quaternion == pytest.approx(quaternion, abs=1e-6)
    assert sample.timestamp_us == 0  # no timestamp item


def test_quaternion_wins_over_euler():
    frame = build_yesense_frame(3, accel=(0, 0, 9.8), gyro_dps=(0, 0, 0), euler_deg=(0, 0, 90),
                                quaternion=(1, 0, 0, 0))
    assert parse(frame)[0][0].quaternion == (1.0, 0.0, 0.0, 0.0)


def test_stream_split_at_every_byte_position_gives_the_same_samples():
    expected, _ = parse(STREAM)
    assert [sample.sequence for sample in expected] == [1, 2, 65535]
    for cut in range(len(STREAM) + 1):
        assert parse(STREAM[:cut], STREAM[cut:])[0] == expected, cut
    assert parse(*(STREAM[i:i + 1] for i in range(len(STREAM))))[0] == expected


def test_garbage_before_a_header_is_skipped_and_counted():
    garbage = bytes.fromhex("00 FF 59 10 53 59 59")
    samples, parser = parse(garbage + STREAM)
    assert [sample.sequence for sample in samples] == [1, 2, 65535]
    assert (parser.discarded_bytes, parser.errors) == (len(garbage), 0)


def test_false_header_in_noise_costs_one_error_then_resynchronises():
    false_header = bytes.fromhex("59 53 00 00 02 AA BB 00 00")  # claims a 2-byte payload, wrong checksum
    samples, parser = parse(false_header + STREAM)
    assert [sample.sequence for sample in samples] == [1, 2, 65535]
    assert parser.errors == 1


@pytest.mark.parametrize("offset", [6, 20, -2, -1])  # payload bytes, then CK1 and CK2 themselves
def test_corrupt_frame_is_dropped_and_counted(offset):
    corrupt = bytearray(sample_frame(2))
    corrupt[offset] ^= 0x01
    samples, parser = parse(sample_frame(1) + bytes(corrupt) + sample_frame(3))
    assert [sample.sequence for sample in samples] == [1, 3]
    assert parser.errors == 1


def test_unknown_items_are_skipped_by_their_length():
    frame = build_yesense_frame(4, accel=(0, 0, 9.8), gyro_dps=(1, 2, 3), quaternion=(1, 0, 0, 0),
                                extra_items=[(0x01, b"\xd2\x04"), (0x30, bytes(12))])
    (sample,), parser = parse(frame)
    assert sample.gyro == pytest.approx(tuple(math.radians(v) for v in (1, 2, 3)))
    assert parser.errors == 0


@pytest.mark.parametrize("bad_item", [(0x10, bytes(8)), (0x41, bytes(12)), (0x51, bytes(2))])
def test_known_items_with_the_wrong_size_drop_the_frame(bad_item):
    frame = build_yesense_frame(5, gyro_dps=(0, 0, 0), quaternion=(1, 0, 0, 0), extra_items=[bad_item])
    samples, parser = parse(frame + sample_frame(6))
    assert [sample.sequence for sample in samples] == [6]
    assert parser.errors == 1


def test_item_overrunning_the_payload_drops_the_frame():
    # Payload ends with an item header claiming 12 bytes that are not there; the checksum is still valid.
    frame = build_yesense_frame(5, accel=(0, 0, 9.8), gyro_dps=(0, 0, 0), quaternion=(1, 0, 0, 0),
                                extra_items=[(0x99, b"")])
    truncated_item = bytearray(frame)
    truncated_item[-3] = 12  # the 0x99 item's length byte
    body = bytes(truncated_item[2:-2])
    ck1 = ck2 = 0
    for byte in body:
        ck1 = (ck1 + byte) & 0xFF
        ck2 = (ck2 + ck1) & 0xFF
    samples, parser = parse(truncated_item[:-2] + bytes((ck1, ck2)))
    assert samples == [] and parser.errors == 1


def test_frames_without_gyro_accel_or_attitude_are_counted_as_incomplete():
    frames = [build_yesense_frame(1, accel=(0, 0, 9.8), quaternion=(1, 0, 0, 0)),
              build_yesense_frame(2, gyro_dps=(0, 0, 0), quaternion=(1, 0, 0, 0)),
              build_yesense_frame(3, accel=(0, 0, 9.8), gyro_dps=(0, 0, 0))]
    samples, parser = parse(b"".join(frames))
    assert samples == [] and (parser.incomplete, parser.errors) == (3, 0)


def test_buffer_stays_bounded():
    parser = YesenseParser()
    assert parser.feed(bytes(100_000)) == [] and parser.buffered == 0
    parser.feed(b"\x00" * 10 + b"\x59")
    assert parser.buffered == 1  # possibly the first half of a header
    parser.feed(b"\x53\x00\x00\xff" + bytes(200))  # a header claiming 255 payload bytes, still incomplete
    assert parser.buffered <= MAX_FRAME_SIZE
    assert parser.feed(bytes(100) + STREAM) != []
    assert parser.buffered == 0 and parser.errors == 1


@settings(max_examples=300, deadline=None)
@given(noise=st.binary(max_size=600), cut=st.integers(0, len(STREAM)))
def test_noise_never_raises_and_never_hides_a_later_clean_stream(noise, cut):
    parser = YesenseParser()
    parser.feed(noise)
    assert parser.buffered <= MAX_FRAME_SIZE
    # Flush a possibly pending false header with bytes that cannot form one, then a clean stream follows.
    parser.feed(bytes(MAX_FRAME_SIZE))
    samples = parser.feed(STREAM[:cut]) + parser.feed(STREAM[cut:])
    assert [sample.sequence for sample in samples] == [1, 2, 65535]


def test_serial_reader_needs_pyserial(monkeypatch):
    monkeypatch.setitem(sys.modules, "serial", None)
    with pytest.raises(ImportError, match="pip install pyserial"):
        YesenseSerial("/dev/ttyUSB0")


def test_serial_reader_parses_what_the_port_delivers():
    pytest.importorskip("serial")
    with YesenseSerial("loop://", timeout_s=0.05) as imu:
        imu.port.write(STREAM[:40])
        first = imu.read()
        imu.port.write(STREAM[40:])
        rest = imu.read()
    assert [sample.sequence for sample in first + rest] == [1, 2, 65535]
