"""The IMU sources: the Yesense serial reader (over pyserial's socket:// URL) and the CAN IMU decoder."""

from __future__ import annotations

import socket
import time

import pytest

from hiwalk.hal.errors import HalError
from hiwalk.hal.imu import CanImu, YesenseImu, imu_source
from hiwalk.hal.imu_frames import ImuSample, encode_imu_frame
from hiwalk.hal.yesense import build_yesense_frame
from hiwalk.robot import load_robot


def _wait_for(condition, timeout_s: float = 2.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.005)
    return False


@pytest.fixture
def serial_link():
    """A TCP listener standing in for the USB serial device; yields (url, accept)."""
    server = socket.create_server(("127.0.0.1", 0))
    url = f"socket://127.0.0.1:{server.getsockname()[1]}"
    accepted: list[socket.socket] = []

    def accept() -> socket.socket:
        server.settimeout(2.0)
        connection, _ = server.accept()
        accepted.append(connection)
        return connection

    yield url, accept
    for connection in accepted:
        connection.close()
    server.close()


def _frame(tid: int) -> bytes:
    return build_yesense_frame(tid, accel=(0.0, 0.1, 9.8), gyro_dps=(10.0, 0.0, -5.0),
                               quaternion=(1.0, 0.0, 0.0, 0.0), timestamp_us=1000 * tid)


def test_yesense_imu_keeps_the_newest_sample_and_its_age(serial_link):
    url, accept = serial_link
    imu = YesenseImu(url)
    imu.open()
    try:
        device = accept()
        device.sendall(_frame(1) + b"\x00garbage" + _frame(2)[:9])
        assert _wait_for(lambda: imu.samples == 1)
        device.sendall(_frame(2)[9:] + _frame(3))
        assert _wait_for(lambda: imu.samples == 3)
        sample = imu.latest()
        assert sample.sequence == 3
        assert sample.gyro[0] == pytest.approx(0.17453, abs=1e-4)  # 10 deg/s
        assert imu.age_s() < 1.0
        assert imu.alive()
    finally:
        imu.close()


def test_a_dead_reader_is_reported_not_hidden(serial_link):
    url, accept = serial_link
    imu = YesenseImu(url)
    imu.open()
    try:
        device = accept()
        device.sendall(_frame(1))
        assert _wait_for(lambda: imu.samples == 1)
        device.close()  # the cable comes out
        assert _wait_for(lambda: not imu.alive())
        age = imu.age_s()
        time.sleep(0.02)
        assert imu.age_s() > age
        with pytest.raises(HalError, match=r"the serial reader stopped"):
            imu.latest()
    finally:
        imu.close()


def test_a_missing_serial_device_is_named():
    with pytest.raises(HalError, match="IMU /dev/hiwalk-no-such-imu: cannot open the serial port"):
        YesenseImu("/dev/hiwalk-no-such-imu").open()


def test_can_imu_counts_gaps_and_garbage():
    clock = [10.0]
    imu = CanImu(clock=lambda: clock[0])
    assert imu.latest() is None and imu.age_s() == float("inf")
    for sequence in (1, 2, 5):
        imu.feed(encode_imu_frame(ImuSample((1, 0, 0, 0), (0, 0, 0), (0, 0, 9.81), sequence, 0))[1])
    imu.feed(b"\x00" * 12)
    clock[0] = 10.5
    assert imu.latest().sequence == 5
    assert imu.missed == 2 and imu.decode_errors == 1 and imu.samples == 3
    assert imu.age_s() == pytest.approx(0.5)


def test_robot_yaml_picks_the_source():
    robot = load_robot()
    source = imu_source(robot)
    expected = YesenseImu if robot.imu.source == "yesense" else CanImu
    assert isinstance(source, expected)
