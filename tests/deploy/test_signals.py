"""Every way the process is told to stop ends the session as a normal end does, whenever it lands (a garbage
collector's callback included), with meta.json saying how it ended and the exit code per signal."""

from __future__ import annotations

import gc
import os
import pty
import signal

import pytest

from hiwalk.deploy.cli import run_session
from hiwalk.deploy.commands import KeyboardCommand
from hiwalk.deploy.loop import DeployLoop
from hiwalk.deploy.session import EXIT_CODES, Session
from hiwalk.deploy.state_machine import EndReason, Event, State
from hiwalk.deploy.telemetry import read_meta
from hiwalk.shipped import DEFAULT_POLICY

from .conftest import quick_options

SIGNALS = {signal.SIGINT: "interrupt", signal.SIGTERM: "terminate", signal.SIGHUP: "hangup",
           signal.SIGQUIT: "quit"}
# After the signal: the states the session goes through (PASSIVE is zero torque already: straight to DAMP).
AFTER = {State.PASSIVE: ["damp"], State.RAMP: ["sit", "rest", "damp"], State.STAND: ["sit", "rest", "damp"],
         State.WALK: ["stop", "sit", "rest", "damp"]}


def signal_in(monkeypatch, state: State, signums: list[int], cycles_in: int = 2) -> list[int]:
    """Send `signums` to this process (each one cycle apart) once the loop has spent `cycles_in` cycles in
    `state`; the cycle indices they were sent at."""
    step, sent, seen = DeployLoop.step, [], []

    def stepping(loop: DeployLoop) -> bool:
        if loop.machine.state is state:
            seen.append(loop.cycle_index)
        if len(seen) > cycles_in and len(sent) < len(signums):  # the first in `state`, the others after it
            sent.append(loop.cycle_index)
            os.kill(os.getpid(), signums[len(sent) - 1])
        return step(loop)

    monkeypatch.setattr(DeployLoop, "step", stepping)
    return sent


def _after(meta: dict, state: State) -> list[str]:
    targets = [t[1] for t in meta["transitions"]]
    return targets[targets.index(state.value) + 1:]


@pytest.mark.parametrize("state", [State.PASSIVE, State.RAMP, State.STAND, State.WALK], ids=lambda s: s.value)
@pytest.mark.parametrize("signum", list(SIGNALS), ids=lambda s: signal.Signals(s).name)
def test_each_signal_in_each_state_comes_to_rest_then_damp_with_its_exit_code(tmp_path, monkeypatch,
                                                                              signum, state):
    before = signal.getsignal(signum)
    sent = signal_in(monkeypatch, state, [signum], cycles_in=0 if state is State.PASSIVE else 2)
    options = quick_options(DEFAULT_POLICY, tmp_path, command="0.3,0,0", rest_time=0.1)
    code = run_session(options)
    assert sent and code == EXIT_CODES[SIGNALS[signum]] == 128 + signum
    [folder] = tmp_path.iterdir()
    meta = read_meta(folder)
    assert meta["exit"] == SIGNALS[signum] and meta["exit_code"] == code and meta["ended"]
    assert _after(meta, state) == AFTER[state]
    cause = next(t[4] for t in meta["transitions"] if t[2] == "end")
    assert cause.startswith(signal.Signals(signum).name)
    assert [s["signal"] for s in meta["signals"]] == [signal.Signals(signum).name]
    assert meta["message"].startswith(signal.Signals(signum).name)
    assert signal.getsignal(signum) is before  # the handler is given back


def test_a_second_signal_while_coming_to_rest_releases_the_robot(tmp_path, monkeypatch):
    signal_in(monkeypatch, State.WALK, [signal.SIGHUP, signal.SIGTERM])
    code = run_session(quick_options(DEFAULT_POLICY, tmp_path, command="0.3,0,0", rest_time=5.0))
    meta = read_meta(next(tmp_path.iterdir()))
    assert _after(meta, State.WALK) == ["stop", "damp"]  # released while stopping: straight to DAMP
    # today's rule (state_machine.StateMachine.request): a signal's release is that signal's ending
    assert code == EXIT_CODES["terminate"] and meta["exit"] == "terminate"
    assert [s["signal"] for s in meta["signals"]] == ["SIGHUP", "SIGTERM"]


class SignalInGarbageCollection:
    """A gc callback that sends `signum` to this process the first time a collection starts while armed: the
    handler then runs inside the callback, where an exception it raised would be discarded."""

    def __init__(self, signum: int) -> None:
        self.signum, self.armed, self.fired = signum, False, False

    def __call__(self, phase: str, info: dict) -> None:
        if self.armed and not self.fired and phase == "start":
            self.fired = True
            os.kill(os.getpid(), self.signum)
            sum(range(1000))  # bytecodes after the kill, still inside the callback: the handler runs here

    def __enter__(self) -> SignalInGarbageCollection:
        gc.callbacks.append(self)
        return self

    def __exit__(self, *exc: object) -> None:
        gc.callbacks.remove(self)


def test_a_sigterm_landing_in_a_gc_callback_while_connecting_is_not_lost(tmp_path, monkeypatch,
                                                                         capsys):
    connect = Session.connect

    def connect_collecting(session: Session) -> None:
        callback.armed = True
        gc.collect()
        connect(session)

    monkeypatch.setattr(Session, "connect", connect_collecting)
    with SignalInGarbageCollection(signal.SIGTERM) as callback:
        code = run_session(quick_options(DEFAULT_POLICY, tmp_path))
    assert callback.fired and code == EXIT_CODES["terminate"]
    assert "SIGTERM before the motors were driven: nothing moved" in capsys.readouterr().err
    assert read_meta(next(tmp_path.iterdir()))["exit"] == "terminate"


def test_a_signal_landing_in_a_gc_callback_while_walking_is_not_lost(tmp_path, monkeypatch):
    step = DeployLoop.step

    def stepping(loop: DeployLoop) -> bool:
        if loop.machine.state is State.WALK and not callback.fired:
            callback.armed = True
            gc.collect()
        return step(loop)

    monkeypatch.setattr(DeployLoop, "step", stepping)
    with SignalInGarbageCollection(signal.SIGQUIT) as callback:
        code = run_session(quick_options(DEFAULT_POLICY, tmp_path, command="0.3,0,0"))
    meta = read_meta(next(tmp_path.iterdir()))
    assert callback.fired and code == EXIT_CODES["quit"] and _after(meta, State.WALK) == AFTER[State.WALK]


@pytest.mark.parametrize("how", ["hung up", "end of file"])
def test_a_closed_keyboard_terminal_is_a_normal_end(how):
    controller, terminal = pty.openpty()
    stream = os.fdopen(terminal, "rb", buffering=0)
    keyboard = KeyboardCommand(stream)
    try:
        os.write(controller, b"w")
        assert keyboard.operator_requests(None, 0.0) == [] and keyboard.command(0.0)[0] == pytest.approx(0.1)
        if how == "hung up":
            os.close(controller)  # reads on the terminal side now fail with EIO
        else:
            os.dup2(os.open(os.devnull, os.O_RDONLY), terminal)  # reads now return end of file
        [request] = keyboard.operator_requests(None, 0.0)
        assert request.event is Event.END and request.end_reason is EndReason.HANGUP
        assert request.cause.startswith("keyboard: ")
        assert not keyboard.command(1.0).any()  # nobody steers any more: zero command
        assert keyboard.operator_requests(None, 0.0) == []  # one end, not one a cycle (a second END releases the robot)
    finally:
        keyboard.close()
        stream.close()
        if how != "hung up":
            os.close(controller)
