"""The mock paced by the wall clock (as hiwalk-mock runs it) and the hiwalk-mock command line."""

from __future__ import annotations

import random
import re
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from hiwalk.hal.bus import JointCommand, MotorBus, expand_channels, open_can_channel, socketcan_missing
from hiwalk.hal.errors import HalError
from hiwalk.hal.protocol import Mode
from hiwalk.mock import MockRobot
from hiwalk.mock.cli import main
from hiwalk.robot import load_robot

ROBOT = load_robot()
CONTROL_PERIOD = 1.0 / ROBOT.policy_rate_hz
N = len(ROBOT.joints)


def test_realtime_mock_answers_a_wall_clock_bus(channels):
    mock = MockRobot(ROBOT, channels=channels, initial="hanging")
    bus = MotorBus(ROBOT, interface="virtual", channels=channels, reply_window_s=0.2)  # a busy machine
    hold = JointCommand(Mode.MIT, ROBOT.array("default_position"), np.zeros(N), np.zeros(N),
                        ROBOT.array("kp"), ROBOT.array("kd"))
    stop = threading.Event()
    with mock, bus:
        runner = threading.Thread(target=mock.run_realtime, args=(stop,))
        start = time.monotonic()
        runner.start()
        try:
            for _ in range(15):
                bus.cycle(hold, timeout_s=0.2)
                time.sleep(CONTROL_PERIOD / 2)
            state = bus.cycle(hold, timeout_s=10.0)  # returns once every motor answered
        finally:
            stop.set()
            runner.join()
        elapsed = time.monotonic() - start
    # What holds however busy the machine is: every motor answered in MIT mode, and the mock, however far
    # behind, never ran ahead of the wall clock (how far behind it falls is benchmarks/' business).
    assert all(mode is Mode.MIT for mode in state.mode)
    assert np.isfinite(state.position).all()
    assert 0.0 < mock.sim_time <= elapsed + mock.physics_dt


@pytest.mark.skipif(socketcan_missing("probe") is None, reason="this machine has SocketCAN")
def test_hiwalk_mock_without_socketcan_says_so_in_one_sentence(capsys):
    assert main(["--can", "vcan0"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0
    assert "--can vcan0: this machine has no SocketCAN support" in err
    assert "hiwalk-deploy --mock" in err


def test_hiwalk_mock_wants_one_channel_per_port(capsys):
    assert main(["--can", "a,b", "--interface", "virtual"]) == 2
    ports = ROBOT.can.ports
    expected = f"expected {len(ports)} channels, one per port of robot.yaml ({', '.join(ports)})"
    assert expected in capsys.readouterr().err


def test_hiwalk_mock_names_a_bad_robot_directory(capsys, tmp_path):
    assert main(["--robot", str(tmp_path), "--can", "a", "--interface", "virtual"]) == 2
    assert f"{tmp_path / 'robot.yaml'}: no such file" in capsys.readouterr().err


def test_hiwalk_mock_holds_the_robot_until_a_host_speaks(capsys, channels):
    assert main(["--can", ",".join(channels.values()), "--interface", "virtual", "--seconds", "0.2"]) == 0
    out = capsys.readouterr().out
    assert "stopped at 0.00 s simulated" in out and "a host spoke" not in out


def test_hiwalk_mock_runs_for_the_time_asked_from_the_first_frame(capsys, channels):
    host = MotorBus(ROBOT, interface="virtual", channels=channels)
    done = threading.Event()

    def speak() -> None:
        # from 0.3 s on, every 50 ms, as a host does: a single frame is lost if it comes before the mock listens
        done.wait(0.3)
        while not done.wait(0.05):
            host.send(JointCommand.idle(Mode.STOP, N))

    speaker = threading.Thread(target=speak)
    with host:
        started = time.monotonic()
        speaker.start()
        try:
            assert main(["--can", ",".join(channels.values()), "--interface", "virtual", "--seconds", "0.8"]) == 0
        finally:
            done.set()
            speaker.join()
        wall = time.monotonic() - started
    out = capsys.readouterr().out
    assert "a host spoke; simulating from 0.00 s" in out
    simulated = float(re.search(r"stopped at ([\d.]+) s simulated", out).group(1))
    assert wall >= 0.8
    assert 0.0 < simulated <= 0.8 + 1e-3  # paced by the wall clock: never ahead of it


def test_the_mock_is_held_until_its_first_frame_and_takes_it(channels):
    mock = MockRobot(ROBOT, channels=channels)
    host = MotorBus(ROBOT, interface="virtual", channels=channels, clock=lambda: mock.sim_time, stamp=lambda t: t)
    with mock, host:
        stop = threading.Event()
        threading.Timer(0.1, stop.set).start()
        assert not mock.wait_for_host(stop) and mock.sim_time == 0.0
        host.send(JointCommand.idle(Mode.BRAKE, N))
        assert mock.wait_for_host(threading.Event()) and mock.sim_time == 0.0
        mock.advance(mock.physics_dt)
        state = host.receive(0.0)
    assert all(mode is Mode.BRAKE for mode in state.mode)  # every motor answered: the first frame was taken too


def test_hiwalk_mock_in_its_own_process_answers_a_probe_over_udp():
    """The rehearsal for a machine without SocketCAN, as far as it is deterministic: `hiwalk-mock` in its own
    process on python-can's UDP bus answers every motor's identification and state the deploy asks for before
    anything moves. The whole two-process session runs on the wall clock, so its figures live in
    benchmarks/udp_rehearsal.py."""
    first_port = str(random.Random().randrange(20000, 60000, len(ROBOT.can.ports)))
    try:
        open_can_channel("udp_multicast", first_port, fd=True).shutdown()
    except HalError as error:
        pytest.skip(f"no UDP multicast on this host: {error}")
    mock = subprocess.Popen([sys.executable, "-m", "hiwalk.mock.cli", "--interface", "udp_multicast",
                             "--can", first_port, "--seconds", "30"], stdout=subprocess.PIPE, text=True)
    channels = expand_channels(ROBOT, first_port)
    try:
        assert any("answering on udp_multicast" in line for line in mock.stdout)  # after its real-time line
        with MotorBus(ROBOT, interface="udp_multicast", channels=channels) as host:
            motors = host.probe(timeout_s=20.0)  # returns as soon as every motor has answered everything
    finally:
        mock.send_signal(signal.SIGTERM)
        out, _ = mock.communicate(timeout=30)
    assert mock.returncode == 0
    assert sorted(motors) == sorted(joint.name for joint in ROBOT.joints)
    assert "a host spoke" in out
