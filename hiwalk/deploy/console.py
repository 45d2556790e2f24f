"""The operator's side of a session: the interface every command source implements (`CommandSource`: the
velocity command, and the state requests an operator source, keyboard or gamepad, hands the loop), and the
one-line live status an interactive session shows in the terminal.

The loop asks its command source once per cycle for `operator_requests(machine, now)`;
the status line runs in a thread of its own, a few times a second, and only reads what the loop publishes: it
costs the loop nothing but the interpreter's switches.
"""

from __future__ import annotations

import shutil
import sys
import threading
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol, TextIO

import numpy as np

from hiwalk.deploy.state_machine import EndReason, Event, State, StateMachine

STATUS_PERIOD_S = 0.25


@dataclass(frozen=True)
class OperatorRequest:
    """A state change the operator asks for: the event, why (recorded with the transition), and the reason the
    session ends with if it ends there."""

    event: Event
    cause: str
    end_reason: EndReason = EndReason.FINISHED


class RunningLoop(Protocol):
    """What the operator's side reads of the session's loop (hiwalk.deploy.loop.DeployLoop), named here so that
    the loop can hold its command source without the two modules importing each other."""

    machine: StateMachine
    started_at: float
    times: Any  # the loop's own timings: work (DurationStats), missed
    bus: Any  # the motor bus: stats
    driver: Any  # the policy driver: command_low, command_high
    log: Any  # the run log: folder, event()


class CommandError(ValueError):
    """A command option or script that cannot be used; the message names the file or option and the field."""


class CommandSource(ABC):
    @abstractmethod
    def command(self, walk_time_s: float) -> np.ndarray:
        """(3,) vx, vy, wz for `walk_time_s` seconds after the policy started."""

    def operator_requests(self, machine: StateMachine, now: float) -> list[OperatorRequest]:
        """State requests the operator made since the last call, for the session `machine` runs, at `now`
        (session clock); called once per cycle, before command()."""
        return []

    def attach(self, loop: RunningLoop) -> None:  # noqa: B027 (only operator sources use the loop)
        """The session's loop is built (not yet begun): its bounds, run log and state are there to use."""

    def controls(self) -> str | None:
        """What the operator's keys or buttons do, in one line (None: no operator)."""
        return None

    def finished(self, walk_time_s: float) -> bool:
        """The source has nothing more to say at `walk_time_s`: the session ends (comes to rest)."""
        return False

    def close(self) -> None:  # noqa: B027 (most sources hold nothing)
        """Give back what the source holds (the terminal)."""


def status_text(loop: RunningLoop, command: np.ndarray | None, warnings: list[str]) -> str:
    """state, command, the loop's own work per cycle, warnings: `walk vx +0.30 vy +0.00 wz +0.00 | work p50 0.9
    p99 1.4 ms | 2 deadline misses`."""
    machine = loop.machine
    parts = [f"{machine.state.value:<7}"]
    if command is not None:
        parts[0] += " " + " ".join(f"{axis} {value:+.2f}" for axis, value in zip(("vx", "vy", "wz"), command,
                                                                                  strict=True))
    work = loop.times.work
    if work.count:
        parts.append(f"work p50 {work.quantile(0.5) * 1e3:.2f} p99 {work.quantile(0.99) * 1e3:.2f} ms")
    notes = list(warnings)
    if loop.times.missed:
        notes.append(f"{loop.times.missed} deadline misses")
    stats = loop.bus.stats
    if stats.lost or stats.late:
        notes.append(f"replies lost {stats.lost} late {stats.late}")
    if machine.ending is not None and machine.state is not State.DAMP:
        notes.append("ending: coming to rest")
    if machine.state is State.DAMP and machine.history:
        notes.append(f"damp: {machine.history[-1].cause}")
    return " | ".join(parts + ([", ".join(notes)] if notes else []))


class StatusLine:
    """status_text, rewritten in place on a terminal every STATUS_PERIOD_S from a thread of its own."""

    def __init__(self, loop: RunningLoop, describe: Callable[[], tuple[np.ndarray | None, list[str]]],
                 stream: TextIO | None = None, period_s: float = STATUS_PERIOD_S) -> None:
        self.loop, self.describe = loop, describe
        self.stream = stream if stream is not None else sys.stderr
        self.period_s = period_s
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def text(self) -> str:
        return status_text(self.loop, *self.describe())

    def start(self) -> None:
        """Start showing, on a terminal only: a file or pipe gets no line rewritten in place."""
        if self._thread is None and self.stream.isatty():
            self._thread = threading.Thread(target=self._show, name="hiwalk-status", daemon=True)
            self._thread.start()

    def _show(self) -> None:
        while not self._stop.wait(self.period_s):
            width = shutil.get_terminal_size().columns - 1
            self.stream.write("\r\x1b[K" + self.text()[:width])
            self.stream.flush()

    def stop(self) -> None:
        if self._thread is not None:
            self._stop.set()
            self._thread.join()
            self._thread = None
            self.stream.write("\n")
            self.stream.flush()
