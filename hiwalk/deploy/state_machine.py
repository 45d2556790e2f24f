"""The deploy session's states and the only transitions between them.

CONNECT -> PASSIVE -> RAMP -> STAND <-> WALK, and every state -> DAMP, which is final: once the motors brake,
nothing but a new session moves them again. WALK -> STAND goes through RAMP so leaving the policy is a smooth
move back to the default pose. Pure logic (no I/O, no clock of its own) so tests drive it with plain numbers.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass


class State(enum.Enum):
    CONNECT = "connect"  # checks: policy vs robot, motors answer, no faults
    PASSIVE = "passive"  # zero torque, reading the start pose
    RAMP = "ramp"  # smooth, velocity-limited move to the default pose
    STAND = "stand"  # PD hold of the default pose
    WALK = "walk"  # the policy drives
    DAMP = "damp"  # motors brake; final


class Event(enum.Enum):
    CONNECTED = "connected"  # every check passed
    START = "start"  # begin the ramp
    RAMP_DONE = "ramp_done"
    WALK = "walk"
    STAND = "stand"  # leave the policy, ramp back to the default pose
    DAMP = "damp"


class EndReason(enum.Enum):
    """Why the session entered DAMP; the CLI turns it into the exit code."""

    FINISHED = "finished"  # the duration ran out or the operator ended the session
    SAFETY = "safety"  # the safety layer tripped
    INTERRUPT = "interrupt"  # SIGINT (Ctrl-C)
    TERMINATE = "terminate"  # SIGTERM
    ERROR = "error"  # an unexpected exception


_TRANSITIONS: dict[tuple[State, Event], State] = {
    (State.CONNECT, Event.CONNECTED): State.PASSIVE,
    (State.PASSIVE, Event.START): State.RAMP,
    (State.RAMP, Event.RAMP_DONE): State.STAND,
    (State.STAND, Event.WALK): State.WALK,
    (State.WALK, Event.STAND): State.RAMP,
    **{(state, Event.DAMP): State.DAMP for state in State if state is not State.DAMP},
}


@dataclass(frozen=True)
class Transition:
    source: State
    target: State
    event: Event
    time: float
    cause: str


@dataclass(frozen=True)
class Schedule:
    """Automatic transitions; None leaves that step to the operator."""

    # Zero torque before the ramp starts by itself: one 50 Hz cycle reads the start pose; a robot standing on
    # its feet sags at zero torque, so longer only for a hanging robot.
    passive_s: float | None = 0.02
    stand_s: float | None = 2.0  # PD hold before walking starts by itself (the first time only: an operator's
    #                              STAND is not undone by the schedule)


class StateMachine:
    def __init__(self, schedule: Schedule, now: float) -> None:
        self.schedule = schedule
        self.state = State.CONNECT
        self.entered_at = now
        self.end_reason: EndReason | None = None
        self.history: list[Transition] = []

    def time_in_state(self, now: float) -> float:
        return now - self.entered_at

    def allows(self, event: Event) -> bool:
        return (self.state, event) in _TRANSITIONS

    def request(self, event: Event, now: float, cause: str,
                end_reason: EndReason = EndReason.FINISHED) -> Transition | None:
        """Take the transition `event` names from the current state; None when there is none (ignored)."""
        target = _TRANSITIONS.get((self.state, event))
        if target is None:
            return None
        transition = Transition(self.state, target, event, now, cause)
        if target is State.DAMP:
            self.end_reason = end_reason
        self.state, self.entered_at = target, now
        self.history.append(transition)
        return transition

    def automatic(self, now: float, *, ramp_done: bool) -> Transition | None:
        """Take the transition the schedule (or the end of the ramp) calls for now; None when none is due."""
        elapsed = self.time_in_state(now)
        passive_s, stand_s = self.schedule.passive_s, self.schedule.stand_s
        if self.state is State.RAMP and ramp_done:
            return self.request(Event.RAMP_DONE, now, "ramp reached the default pose")
        if self.state is State.PASSIVE and passive_s is not None and elapsed >= passive_s:
            return self.request(Event.START, now, f"schedule: ramp after {passive_s:g} s passive")
        if (self.state is State.STAND and stand_s is not None and elapsed >= stand_s
                and not any(t.target is State.WALK for t in self.history)):
            return self.request(Event.WALK, now, f"schedule: walk after {stand_s:g} s standing")
        return None
