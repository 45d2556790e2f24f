"""Every way a process is told to stop, routed into the session as state the start-up and the loop read.

A handler only appends the signal's number to a deque (an atomic append, nothing raised): a signal that lands
while a garbage-collector callback, a finaliser or a C call runs is kept all the same (an exception raised
from a handler there is discarded by Python: "Exception ignored in: gc_callback"). Who reads it:

- before the loop runs, `SignalLatch.check()` at each start-up step raises SignalInterrupt from ordinary code
  (nothing has been driven: the start is abandoned, one line, exit code per signal);
- once the loop runs, `SignalRequests` hands each signal to the loop as an operator request, one cycle later at
  most: SIGINT, SIGTERM, SIGHUP and SIGQUIT are a normal END (come to rest, hold, then DAMP; a second one
  releases the robot, as key x does), SIGUSR1 walks and SIGUSR2 stands;
- while the session closes, signals are latched and recorded, not acted on: the loop has braked the motors.

SIGKILL cannot be caught: the motors' own command timeout brakes them (docs/safety.md).
"""

from __future__ import annotations

import collections
import signal
import time
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

from hiwalk.deploy.console import CommandSource, OperatorRequest
from hiwalk.deploy.state_machine import EndReason, Event, StateMachine

if TYPE_CHECKING:
    from hiwalk.deploy.loop import DeployLoop

# A stop signal -> (the name the session's records use, why the session ended). The exit code is 128 + the
# signal's number, as a shell reports a process the signal killed (session.EXIT_CODES).
STOP_SIGNALS: dict[int, tuple[str, EndReason]] = {
    signal.SIGINT: ("SIGINT (Ctrl-C)", EndReason.INTERRUPT),
    signal.SIGTERM: ("SIGTERM", EndReason.TERMINATE),
    signal.SIGHUP: ("SIGHUP (terminal or SSH connection closed)", EndReason.HANGUP),
    signal.SIGQUIT: ("SIGQUIT", EndReason.QUIT),
}
STEP_SIGNALS: dict[int, tuple[Event, str]] = {signal.SIGUSR1: (Event.WALK, "SIGUSR1"),
                                             signal.SIGUSR2: (Event.STAND, "SIGUSR2")}
END_CODES = {EndReason.INTERRUPT: "interrupt", EndReason.TERMINATE: "terminate", EndReason.HANGUP: "hangup",
             EndReason.QUIT: "quit"}


class SignalInterrupt(KeyboardInterrupt):
    """A stop signal before the loop runs: abandons the start (nothing has been driven yet). Raised by
    `SignalLatch.check()`, never from a handler."""

    def __init__(self, signum: int) -> None:
        self.signum = signum
        self.name = signal.Signals(signum).name
        self.code = END_CODES[STOP_SIGNALS[signum][1]]
        super().__init__(self.name)


class SignalLatch:
    """Installs a latching handler for the stop and step signals (`restore` gives the previous ones back)."""

    def __init__(self) -> None:
        self._pending: collections.deque[int] = collections.deque()
        self.received: list[dict[str, Any]] = []  # every signal, for meta.json
        self.acting = True  # False while the session closes: latched and recorded only
        self._previous = {signum: signal.signal(signum, self._latch) for signum in (*STOP_SIGNALS, *STEP_SIGNALS)}

    def _latch(self, signum: int, frame: object) -> None:
        self.received.append({"signal": signal.Signals(signum).name, "wall": time.time(), "acted": self.acting})
        if self.acting:
            self._pending.append(signum)

    def check(self) -> None:
        """Between start-up steps: SignalInterrupt when a stop signal has come (step signals wait for the loop)."""
        for signum in self._pending:
            if signum in STOP_SIGNALS:
                raise SignalInterrupt(signum)

    def take(self) -> Iterator[int]:
        """The signals received since the last call, oldest first."""
        while self._pending:
            yield self._pending.popleft()

    def close(self) -> None:
        """From here on a signal is recorded, not acted on (the session is closing)."""
        self.acting = False
        self._pending.clear()

    def restore(self) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)


class SignalRequests(CommandSource):
    """A command source with the latched signals added to its operator requests: the loop pulls them each cycle
    (DeployLoop._take_requests), so no handler touches the loop."""

    def __init__(self, commands: CommandSource, latch: SignalLatch) -> None:
        self.inner, self.latch = commands, latch

    def command(self, walk_time_s: float) -> Any:
        return self.inner.command(walk_time_s)

    def finished(self, walk_time_s: float) -> bool:
        return self.inner.finished(walk_time_s)

    def operator_requests(self, machine: StateMachine, now: float) -> list[OperatorRequest]:
        requests = self.inner.operator_requests(machine, now)
        for signum in self.latch.take():
            if signum in STOP_SIGNALS:
                cause, reason = STOP_SIGNALS[signum]
                requests.append(OperatorRequest(Event.END, cause, reason))
            else:
                event, cause = STEP_SIGNALS[signum]
                requests.append(OperatorRequest(event, cause))
        return requests

    def attach(self, loop: DeployLoop) -> None:
        self.inner.attach(loop)

    def controls(self) -> str | None:
        return self.inner.controls()

    def close(self) -> None:
        self.inner.close()
