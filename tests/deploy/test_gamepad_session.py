"""A recorded gamepad stream drives a lockstep mock session with the shipped policy: stand, walk forward, turn,
side-step, let go of the deadman (a standing stop), e-stop (bad gamepad input: tests/test_bad_input.py)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from hiwalk.deploy.cycle_record import STATES
from hiwalk.deploy.gamepad import GamepadOptions
from hiwalk.deploy.loop import LoopConfig
from hiwalk.deploy.session import Session
from hiwalk.deploy.state_machine import EndReason, State
from hiwalk.deploy.telemetry import read_cycles, read_events
from hiwalk.shipped import DEFAULT_POLICY

from .conftest import quick_options
from .test_ending import tilt

STREAM = Path(__file__).parent.parent / "data" / "gamepad_session.jsonl"


def recorded(path: Path) -> list[list]:
    return [row for line in path.read_text().splitlines() if (record := json.loads(line))["kind"] == "pad"
            for row in record["events"]]


def test_a_recorded_stream_drives_the_session_through_exactly_the_intended_states(tmp_path):
    # the operator takes every step (the schedule waits), with the ramps and holds hiwalk-deploy has
    options = quick_options(DEFAULT_POLICY, tmp_path / "runs", command="gamepad", gamepad=GamepadOptions(str(STREAM)),
                            passive_time=None, stand_time=None, rest_time=None, loop=LoopConfig())
    session = Session(options)
    statuses, tilts = {}, []
    try:
        session.open()
        session.connect()
        loop = session.loop
        while loop.step():
            elapsed = loop.clock.now() - loop.started_at
            if any(t.target is State.STAND for t in loop.machine.history) and loop.machine.state is not State.DAMP:
                tilts.append(tilt(session))  # (the mock sags in its first 0.12 s at zero torque: the ramp's)
            for at in (7.0, 10.0, 12.5):  # forward, turning, side-stepping
                if at not in statuses and elapsed >= at:
                    statuses[at] = session.commands._status.text()
    finally:
        session.close("finished", None)
    history = loop.machine.history
    assert [t.target for t in history] == [State.PASSIVE, State.RAMP, State.STAND, State.WALK, State.STOP,
                                           State.RAMP, State.STAND, State.DAMP]
    causes = [t.cause for t in history[1:]]
    assert causes[0] == "gamepad: stand (LT+RT+START)" and causes[2] == "gamepad: walk (LT+RT+LB)"
    assert causes[3] == "gamepad: deadman LB let go" and causes[6] == "gamepad: emergency stop (B)"
    assert loop.machine.end_reason is EndReason.INTERRUPT  # as a second Ctrl-C
    walked = history[3].time - loop.started_at
    assert 5.2 <= walked < 5.2 + 0.021  # the walk chord's cycle, not the one pressed during the ramp (1.6 s)
    stopped = history[5].time - history[4].time
    assert stopped <= 1.5  # from letting go to both feet standing and the hand-over
    assert max(tilts) < 0.3  # up from standing to the e-stop
    events = read_events(session.folder)
    assert [row for e in events if e["kind"] == "pad" for row in e["events"]] == recorded(STREAM)
    assert [e["detail"] for e in events if e["kind"] == "pad_chord_ignored"] == ["walk (LT+RT+LB) in ramp"]
    cycles = read_cycles(session.folder)

    def mean_command(start: float, end: float) -> np.ndarray:
        rows = (cycles["time"] > start) & (cycles["time"] < end)
        assert (cycles["state"][rows] == STATES.index(State.WALK)).all()
        return cycles["command"][rows].mean(axis=0)

    forward, turning, side = mean_command(6.5, 8.0), mean_command(9.0, 11.0), mean_command(12.0, 13.5)
    assert forward[0] > 0.4 and abs(forward[1]) < 0.01 and abs(forward[2]) < 0.01
    assert 0.1 < turning[0] < 0.25 and turning[2] > 0.5
    assert side[0] == 0 and side[1] > 0.15 and side[2] == 0
    assert statuses[7.0].startswith("walk    vx +0.51 vy +0.00 wz +0.00 | work p50 ")
    assert " wz +0.5" in statuses[10.0] and " vy +0.2" in statuses[12.5]
