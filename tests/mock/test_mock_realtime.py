"""The mock paced by the wall clock (as hiwalk-mock runs it) and the hiwalk-mock command line."""

from __future__ import annotations

import re
import threading
import time

import numpy as np
import pytest

from hiwalk.hal.bus import JointCommand, MotorBus, socketcan_missing
from hiwalk.hal.protocol import Mode
from hiwalk.mock import MockRobot
from hiwalk.mock.cli import main
from hiwalk.robot import load_robot

ROBOT = load_robot()
CONTROL_PERIOD = 1.0 / ROBOT.policy_rate_hz
N = len(ROBOT.joints)


def test_realtime_mock_answers_a_wall_clock_bus(channels):
    mock = MockRobot(ROBOT, channels=channels, initial="hanging")
    bus = MotorBus(ROBOT, interface="virtual", channels=channels)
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


def test_hiwalk_mock_runs_for_the_time_asked(capsys, channels):
    started = time.monotonic()
    assert main(["--can", ",".join(channels.values()), "--interface", "virtual", "--seconds", "0.2"]) == 0
    wall = time.monotonic() - started
    simulated = float(re.search(r"stopped at ([\d.]+) s simulated", capsys.readouterr().out).group(1))
    assert 0.2 <= wall < 10.0
    # Paced by the wall clock: never ahead of it; behind it only as far as a loaded machine makes it.
    assert 0.0 < simulated <= 0.2 + 1e-3
