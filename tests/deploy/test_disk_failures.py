"""Control never waits on telemetry: a run folder that stops taking writes (a full disk, injected as file objects
that raise ENOSPC) stops the logging, not the session; the brake goes out before anything is written; the
ending is still recorded in meta.json."""

from __future__ import annotations

import errno
import pathlib
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from hiwalk.deploy import telemetry
from hiwalk.deploy.cli import run_session
from hiwalk.deploy.loop import DeployLoop, LoopConfig
from hiwalk.deploy.policy_driver import PolicyDriver
from hiwalk.deploy.safety import SafeBus, SafetyLayer, Trip, TripCause
from hiwalk.deploy.session import EXIT_CODES, Session
from hiwalk.deploy.state_machine import State
from hiwalk.deploy.telemetry import read_meta
from hiwalk.hal.protocol import Mode
from hiwalk.shipped import DEFAULT_POLICY

from .conftest import quick_options


def _no_space(*_: object, **__: object) -> None:
    raise OSError(errno.ENOSPC, "No space left on device")


class FullFile:
    """A file object on a full disk: every write, flush and close fails."""

    write = flush = close = staticmethod(_no_space)


class FullDisk:
    """Makes the run folder full from `arm()` on: events, cycle chunks, can.log and new files all fail;
    meta.json's blocks (written at the start) can still be written over."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch) -> None:
        self.monkeypatch = monkeypatch
        self.armed_at: float | None = None

    def arm(self, loop: DeployLoop) -> None:
        log, patch = loop.log, self.monkeypatch
        self.armed_at = loop.clock.now()
        patch.setattr(log.events, "_file", FullFile())
        if log.can_log is not None:
            patch.setattr(log.can_log._writer, "file", FullFile())
        patch.setattr(telemetry.np, "savez", _no_space)
        write_text = pathlib.Path.write_text
        folder = log.folder

        def write_text_full(path: Path, *args: object, **kwargs: object) -> int:
            if folder in path.parents:
                _no_space()
            return write_text(path, *args, **kwargs)

        patch.setattr(pathlib.Path, "write_text", write_text_full)


def fill_disk_at(monkeypatch: pytest.MonkeyPatch, walked_s: float) -> FullDisk:
    """The disk fills `walked_s` into walking (checked before each cycle)."""
    disk, step = FullDisk(monkeypatch), DeployLoop.step

    def stepping(loop: DeployLoop) -> bool:
        machine = loop.machine
        if disk.armed_at is None and machine.state is State.WALK and machine.time_in_state(loop.clock.now()) \
                >= walked_s:
            disk.arm(loop)
        return step(loop)

    monkeypatch.setattr(DeployLoop, "step", stepping)
    return disk


@pytest.mark.parametrize("walked_s", [0.0, 1.0, 30.0])
def test_a_full_disk_while_walking_stops_the_logging_not_the_session(tmp_path, monkeypatch, capsys,
                                                                     walked_s):
    disk = fill_disk_at(monkeypatch, walked_s)
    walk_s = walked_s + 1.0
    options = quick_options(DEFAULT_POLICY, tmp_path, command="0.3,0,0",
                            loop=LoopConfig(ramp_min_s=0.6, damp_hold_s=0.06,
                                            duration_s=0.02 + 0.6 + 0.3 + walk_s))
    code = run_session(options)
    out, err = capsys.readouterr()
    assert disk.armed_at is not None
    assert code == EXIT_CODES["finished"] and "Traceback" not in out + err
    [line] = [line for line in err.splitlines() if "cannot write" in line]
    assert "No space left on device" in line and "the session goes on" in line
    meta = read_meta(next(tmp_path.iterdir()))  # written over its own blocks: no new space needed
    assert meta["exit"] == "finished" and meta["exit_code"] == 0 and meta["ended"]
    assert [t[1] for t in meta["transitions"]][-4:] == ["stop", "sit", "rest", "damp"]  # came to rest as usual
    assert meta["telemetry_failed"]["errno"] == "ENOSPC"


def test_the_brake_goes_out_before_anything_is_written_on_a_trip_and_on_an_exception(tmp_path,
                                                                                     monkeypatch):
    order: list[str] = []
    send = SafeBus.send
    monkeypatch.setattr(SafeBus, "send", lambda bus, command: (order.append(f"send {command.command.mode.name}"),
                                                               send(bus, command))[1])
    def spying(name: str, write: Callable[..., None]) -> Callable[..., None]:
        return lambda *args: (order.append(f"write {name}"), write(*args))[1]

    for writer, name in ((telemetry.EventLog, "write_record"), (telemetry.CycleLog, "flush"),
                         (telemetry.CanTrafficLog, "drain")):
        monkeypatch.setattr(writer, name, spying(name, getattr(writer, name)))
    assess, act = SafetyLayer.assess, PolicyDriver.act
    walked = {"cycles": 0}

    def tripping(layer: SafetyLayer, *args: object) -> Trip | None:
        if walked["cycles"] == 5:
            order.append("trip")
            return Trip(TripCause.TILT, "injected tilt")
        return assess(layer, *args)

    def acting(driver: PolicyDriver, observation: np.ndarray) -> np.ndarray:
        walked["cycles"] += 1
        return act(driver, observation)

    monkeypatch.setattr(SafetyLayer, "assess", tripping)
    monkeypatch.setattr(PolicyDriver, "act", acting)
    assert run_session(quick_options(DEFAULT_POLICY, tmp_path / "trip", command="0.3,0,0")) == EXIT_CODES["safety"]
    after = order[order.index("trip") + 1:]
    assert after[0] == f"send {Mode.BRAKE.name}", after[:3]

    order.clear()
    walked["cycles"] = -100

    def failing(driver: PolicyDriver, observation: np.ndarray) -> np.ndarray:
        order.append("exception")
        raise RuntimeError("injected")

    monkeypatch.setattr(PolicyDriver, "act", failing)
    assert run_session(quick_options(DEFAULT_POLICY, tmp_path / "error", command="0.3,0,0")) == EXIT_CODES["error"]
    after = order[order.index("exception") + 1:]
    assert after[0] == f"send {Mode.BRAKE.name}", after[:3]


def test_a_full_disk_before_the_start_is_one_line_and_nothing_moves(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(pathlib.Path, "write_text", lambda *a, **k: _no_space())
    opened = []
    monkeypatch.setattr(Session, "connect", lambda session: opened.append(session))
    code = run_session(quick_options(DEFAULT_POLICY, tmp_path))
    err = capsys.readouterr().err
    assert code == EXIT_CODES["usage"] and not opened and "Traceback" not in err
    [line] = err.strip().splitlines()
    assert "cannot write the run folder" in line and "No space left on device" in line


def test_a_run_folder_that_cannot_be_made_is_one_line(tmp_path, capsys):
    blocked = tmp_path / "file"
    blocked.write_text("not a folder")
    assert run_session(quick_options(DEFAULT_POLICY, blocked / "runs")) == EXIT_CODES["usage"]
    [line] = capsys.readouterr().err.strip().splitlines()
    assert line.startswith("hiwalk-deploy: --runs ") and "cannot make a run folder" in line
