"""The control loop's sense of time: real time (sleep to the next period) or lockstep with the mock.

The loop does the same thing with either clock, once per period:

    tick = clock.wait_next_tick()      # the rest of the last period passes (sleep / simulate)
    bus.request_state()
    clock.wait_for_replies()           # with the in-process mock: it simulates one physics step and answers
    state = bus.receive(clock.reply_timeout_s)
    ... compute the command, send it (the mock takes it at its next physics step) ...

- RealTimeClock on the robot: sleeps to each period's start; receive() waits up to reply_timeout_s.
- RealTimeClock with the in-process mock (`--mock`): the mock simulates the rest of each period in the loop's
  own thread, then the clock sleeps to the period's wall-clock start. Simulated time keeps pace with the wall
  clock, and the simulator never competes with the loop for the interpreter (as a simulator thread would);
  its cost shows as less sleep. On a machine that simulates slower than real time, a period that only ran
  late because of the simulator's own time is not the loop's deadline miss: the schedule is pushed back by
  that time (`stretched_s`), simulated time falls behind the wall clock, and the loop's deadlines and
  overrun trips still measure the loop alone.
- LockstepClock: the same without sleeping: simulated time as fast as the CPU allows (tests).

`now()` is the time the bus and the IMU age their data with: simulated seconds whenever the mock is
stepped, so "motor data older than N ms" means simulated milliseconds there.
"""

from __future__ import annotations

import math
import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol


@dataclass(frozen=True)
class Tick:
    index: int
    scheduled: float  # when this period should have started (wall clock; simulated time in lockstep)
    started: float  # when it did
    missed: bool  # the previous cycle ran past this period's start (no wait happened)

    @property
    def lateness(self) -> float:
        return self.started - self.scheduled


class Simulator(Protocol):
    """What a clock steps: the in-process mock robot."""

    sim_time: float
    physics_dt: float

    def advance(self, seconds: float) -> None: ...


class ControlClock(ABC):
    period_s: float
    reply_timeout_s: float  # how long receive() may wait for the motors' replies

    @abstractmethod
    def now(self) -> float:
        """Seconds on this clock (monotonic)."""

    @abstractmethod
    def start(self) -> None:
        """The next `wait_next_tick` starts period 0 at once."""

    @abstractmethod
    def wait_next_tick(self) -> Tick: ...

    @abstractmethod
    def wait_for_replies(self) -> None: ...

    @abstractmethod
    def sleep(self, seconds: float) -> None:
        """Let `seconds` pass outside the cycle (connecting)."""

    @property
    @abstractmethod
    def bus_wait(self) -> Callable[[float], None] | None:
        """MotorBus's `wait` hook: how time passes while the bus waits for replies (the probe); None: the
        bus blocks on its sockets in wall time."""


def _stepper(simulator: Simulator) -> Callable[[float], None]:
    return lambda _remaining_s: simulator.advance(simulator.physics_dt)


# The last stretch before a period starts is spun, not slept: a core (or a virtual CPU) that idled the whole
# wait wakes late and slow, which showed as twice the loop's work and as deadline misses at p99.
SPIN_S = 0.002


class Wall:
    """The wall clock a RealTimeClock keeps: the system's monotonic clock. Tests give one of their own, so that
    no verdict depends on how busy the machine is."""

    def now(self) -> float:
        return time.monotonic()

    def sleep(self, seconds: float) -> None:
        time.sleep(seconds)

    def spin_until(self, deadline: float) -> None:
        while time.monotonic() < deadline:
            pass


SYSTEM_WALL = Wall()


class RealTimeClock(ControlClock):
    """Wall-clock periods. A cycle that runs past the next start is a deadline miss; the periods it swallowed
    are skipped (the schedule keeps its phase) rather than run back to back."""

    reply_timeout_s = 0.004  # the robot's: its replies are all in about 1 ms after the send

    def __init__(self, period_s: float, reply_timeout_s: float = reply_timeout_s,
                 simulator: Simulator | None = None, wall: Wall = SYSTEM_WALL) -> None:
        self.period_s = period_s
        self.simulator = simulator
        self.wall = wall
        # With the mock in this thread the replies are in once it has stepped: nothing to wait for.
        self.reply_timeout_s = 0.0 if simulator is not None else reply_timeout_s
        self._origin = math.nan
        self._index = -1
        self._simulated_s = 0.0  # the simulator's wall time since the last tick
        self.stretched_s = 0.0  # how far the schedule was pushed back for a simulator slower than real time

    def now(self) -> float:
        return self.simulator.sim_time if self.simulator is not None else self.wall.now()

    def start(self) -> None:
        self._origin, self._index = self.wall.now(), -1
        self._simulated_s = self.stretched_s = 0.0

    def _simulate(self, seconds: float) -> None:
        assert self.simulator is not None
        started = self.wall.now()
        self.simulator.advance(seconds)
        self._simulated_s += self.wall.now() - started

    def wait_next_tick(self) -> Tick:
        if math.isnan(self._origin):
            self.start()
        if self.simulator is not None and self._index >= 0:
            self._simulate(self.period_s - self.simulator.physics_dt)
        self._index += 1
        scheduled = self._origin + self._index * self.period_s
        now = self.wall.now()
        if now > scheduled and self._index > 0:
            excused = min(now - scheduled, self._simulated_s)
            self._origin += excused
            self.stretched_s += excused
            scheduled += excused
        self._simulated_s = 0.0
        if now > scheduled and self._index > 0:  # the first tick is never late: start() anchors it
            tick = Tick(self._index, scheduled, now, True)
            self._index = max(self._index, math.floor((now - self._origin) / self.period_s))
            return tick
        if now < scheduled - SPIN_S:
            self.wall.sleep(scheduled - SPIN_S - now)
        self.wall.spin_until(scheduled)
        return Tick(self._index, scheduled, self.wall.now(), False)

    def wait_for_replies(self) -> None:
        """On the robot, receive() itself waits up to reply_timeout_s; the in-process mock steps once."""
        if self.simulator is not None:
            self._simulate(self.simulator.physics_dt)

    def sleep(self, seconds: float) -> None:
        if self.simulator is not None:
            self.simulator.advance(seconds)
        else:
            self.wall.sleep(seconds)

    @property
    def bus_wait(self) -> Callable[[float], None] | None:
        return None if self.simulator is None else _stepper(self.simulator)


class LockstepClock(ControlClock):
    """Simulated time: nothing waits, the mock advances exactly one control period per tick."""

    reply_timeout_s = 0.0

    def __init__(self, simulator: Simulator, period_s: float) -> None:
        self.simulator, self.period_s = simulator, period_s
        self._index = -1

    def now(self) -> float:
        return self.simulator.sim_time

    def start(self) -> None:
        self._index = -1

    def wait_next_tick(self) -> Tick:
        if self._index >= 0:
            self.simulator.advance(self.period_s - self.simulator.physics_dt)
        self._index += 1
        now = self.now()
        return Tick(self._index, now, now, False)

    def wait_for_replies(self) -> None:
        self.simulator.advance(self.simulator.physics_dt)

    def sleep(self, seconds: float) -> None:
        self.simulator.advance(seconds)

    @property
    def bus_wait(self) -> Callable[[float], None]:
        return _stepper(self.simulator)
