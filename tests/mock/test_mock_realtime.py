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

from hiwalk.deploy.cli import main as deploy_main
from hiwalk.deploy.loop import STATES
from hiwalk.deploy.session import EXIT_CODES
from hiwalk.deploy.state_machine import State
from hiwalk.deploy.telemetry import read_cycles, read_meta
from hiwalk.hal.bus import JointCommand, MotorBus, open_can_channel, socketcan_missing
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
                state = bus.cycle(hold, timeout_s=0.2)  # generous: the machine may be busy
                time.sleep(CONTROL_PERIOD / 2)
        finally:
            stop.set()
            runner.join()
        elapsed = time.monotonic() - start
    assert all(mode is Mode.MIT for mode in state.mode)
    assert bus.stats.lost == 0
    assert np.isfinite(state.position).all()
    assert mock.sim_time <= elapsed + mock.physics_dt  # paced: never ahead of the wall clock
    assert mock.sim_time > 0.2 * elapsed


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
    assert 0.8 <= wall < 10.0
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


def rehearse_over_udp(runs) -> tuple[int, str]:
    """One deploy session against `hiwalk-mock` in its own process on fresh UDP ports: (exit code, mock's output)."""
    first_port = str(random.Random().randrange(20000, 60000, len(ROBOT.can.ports)))
    try:
        open_can_channel("udp_multicast", first_port, fd=True).shutdown()
    except HalError as error:
        pytest.skip(f"no UDP multicast on this host: {error}")
    mock = subprocess.Popen([sys.executable, "-m", "hiwalk.mock.cli", "--interface", "udp_multicast",
                             "--can", first_port, "--seconds", "60"], stdout=subprocess.PIPE, text=True)
    try:
        assert "answering on udp_multicast" in mock.stdout.readline()
        code = deploy_main(["--interface", "udp_multicast", "--can", first_port, "--command", "0.3,0,0",
                            "--stand-time", "0.5", "--duration", "4", "--rest-time", "0", "--runs", str(runs)])
    finally:
        mock.send_signal(signal.SIGTERM)
        out, _ = mock.communicate(timeout=30)
    assert mock.returncode == 0
    return code, out


def lost_share(folder) -> float:
    """The share of the motors' replies the deploy never got, over the session."""
    return read_meta(folder)["bus_stats"]["lost"] / (len(read_cycles(folder)["time"]) * len(ROBOT.joints))


def test_hiwalk_mock_and_hiwalk_deploy_walk_in_two_processes_over_udp(tmp_path):
    """The rehearsal for a machine without SocketCAN: the mock in its own process, the deploy unchanged.

    Two real-time processes on a shared 2-core machine: a stretch without CPU for either trips the safety layer
    as it should (a motor's reply or the IMU too old), and a starved mock answers after the deploy's next request
    (counted lost: 5 of some 28,000 replies once in CI, 1.3-2.9 % beside a training run). The deploy rides
    through lost replies by design (docs/reliability.md), so a session that ends in a safety trip or loses more
    than 1 % of them is tried again, twice at most; any other ending fails at once."""
    endings = []
    for attempt in range(3):
        runs = tmp_path / f"attempt{attempt}"
        code, out = rehearse_over_udp(runs)
        [folder] = runs.iterdir()
        lost = lost_share(folder)
        endings.append(f"{read_meta(folder)['message']} (replies lost: {lost:.1%})")
        if code != EXIT_CODES["safety"] and lost <= 0.01:
            break
    assert code == EXIT_CODES["finished"] and lost <= 0.01, endings
    assert "a host spoke" in out
    meta = read_meta(folder)
    assert [t[1] for t in meta["transitions"]] == ["passive", "ramp", "stand", "walk", "stop", "sit", "rest", "damp"]
    cycles = read_cycles(folder)
    assert meta["bus_stats"]["decode_errors"] == 0
    # walked and came to rest upright; released at once (--rest-time 0), a braked Hi falls, so DAMP is left out
    assert cycles["tilt"][cycles["state"] != STATES.index(State.DAMP)].max() < 0.3
