"""The deploy session's states and the only transitions between them.

CONNECT -> PASSIVE -> RAMP -> STAND <-> WALK, and every state -> DAMP, which is final: once the motors brake,
nothing but a new session moves them again. WALK -> STAND goes through STOP (the policy with a zero command until
both feet stand: cut off mid-stride at 0.4 m/s the Hi falls forward) and RAMP, a smooth move back to the default
pose; an END during that STOP turns it into the end's STOP.

A normal end (END: the duration, the command script's end, the operator, SIGINT / SIGTERM) does not brake: a
braked Hi falls from any pose (docs/deploy.md, "Ending a session"). It brings the robot to rest instead:
WALK -> STOP (the policy, zero command, until it stands on both feet) -> SIT (a slow ramp under PD to robot.yaml's
rest pose) -> REST (PD hold of that pose) -> DAMP when the operator releases the robot (a second END, or the
schedule's rest time). A fault still goes straight to DAMP from every state. Pure logic (no I/O, no clock of
its own) so tests drive it with plain numbers.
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
    # The end of a session, after DAMP so that the indices of older run folders' states stay valid.
    STOP = "stop"  # the policy with a zero command, until both feet stand
    SIT = "sit"  # slow ramp under PD to the rest pose
    REST = "rest"  # PD hold of the rest pose until the operator releases the robot


ENDING = (State.STOP, State.SIT, State.REST)


class Event(enum.Enum):
    CONNECTED = "connected"  # every check passed
    START = "start"  # begin the ramp
    RAMP_DONE = "ramp_done"
    WALK = "walk"
    STAND = "stand"  # leave the policy, ramp back to the default pose
    END = "end"  # a normal end: come to rest (again while ending: release, DAMP)
    STOPPED = "stopped"  # both feet stand after the zero command
    DAMP = "damp"


class EndReason(enum.Enum):
    """Why the session entered DAMP; the CLI turns it into the exit code."""

    FINISHED = "finished"  # the duration ran out or the operator ended the session
    SAFETY = "safety"  # the safety layer tripped
    INTERRUPT = "interrupt"  # SIGINT (Ctrl-C)
    TERMINATE = "terminate"  # SIGTERM
    HANGUP = "hangup"  # SIGHUP (terminal or SSH connection closed), or the keyboard's terminal closed
    QUIT = "quit"  # SIGQUIT
    ERROR = "error"  # an unexpected exception


class ExitCode(enum.IntEnum):
    """The process's exit status: each EndReason's (by name), and the refusals before anything moves."""

    FINISHED = 0
    ERROR = 1
    USAGE = 2  # bad usage
    REFUSED = 3  # the policy or the robot description was refused
    HARDWARE = 4  # the hardware check failed
    SAFETY = 5
    HANGUP = 129  # 128 + SIGHUP
    INTERRUPT = 130  # 128 + SIGINT
    QUIT = 131  # 128 + SIGQUIT
    TERMINATE = 143  # 128 + SIGTERM


_TRANSITIONS: dict[tuple[State, Event], State] = {
    (State.CONNECT, Event.CONNECTED): State.PASSIVE,
    (State.PASSIVE, Event.START): State.RAMP,
    (State.RAMP, Event.RAMP_DONE): State.STAND,
    (State.STAND, Event.WALK): State.WALK,
    (State.WALK, Event.STAND): State.STOP,  # then RAMP to the default pose (`StateMachine._target`)
    (State.CONNECT, Event.END): State.DAMP,  # the motors were never driven
    (State.PASSIVE, Event.END): State.DAMP,  # zero torque already: the robot is on its stand or the floor
    (State.RAMP, Event.END): State.SIT,
    (State.STAND, Event.END): State.SIT,
    (State.WALK, Event.END): State.STOP,
    (State.STOP, Event.STOPPED): State.SIT,
    (State.SIT, Event.RAMP_DONE): State.REST,
    **{(state, Event.END): State.DAMP for state in ENDING},  # the operator releases the robot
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
    # PD hold of the rest pose before the motors brake by themselves: the time to support the robot (a braked
    # Hi falls). None: until the operator releases it.
    rest_s: float | None = 5.0


class StateMachine:
    def __init__(self, schedule: Schedule, now: float) -> None:
        self.schedule = schedule
        self.state = State.CONNECT
        self.entered_at = now
        self.end_reason: EndReason | None = None
        self.ending: EndReason | None = None  # why the session is coming to rest, from the first END on
        self.history: list[Transition] = []

    def time_in_state(self, now: float) -> float:
        return now - self.entered_at

    def allows(self, event: Event) -> bool:
        return self._target(event) is not None

    def _target(self, event: Event) -> State | None:
        if self.state is State.STOP and self.ending is None:
            # Stopping to stand, not to end: on to the default pose; an END makes it the end's STOP, the policy
            # still stopping (not a release: nothing has come to rest yet).
            return {Event.STOPPED: State.RAMP, Event.END: State.STOP, Event.DAMP: State.DAMP}.get(event)
        return _TRANSITIONS.get((self.state, event))

    def request(self, event: Event, now: float, cause: str,
                end_reason: EndReason = EndReason.FINISHED) -> Transition | None:
        """Take the transition `event` names from the current state; None when there is none (ignored)."""
        target = self._target(event)
        if target is None:
            return None
        transition = Transition(self.state, target, event, now, cause)
        if event is Event.END and self.ending is None:
            self.ending = end_reason
        if target is State.DAMP:
            # Releasing the robot at the end of a session keeps the reason the end had (a signal's exit code);
            # a trip or an error while coming to rest is what ended the session.
            released = self.ending is not None and end_reason is EndReason.FINISHED
            self.end_reason = self.ending if released else end_reason
        if target is not self.state:  # STOP -> STOP (an END while stopping to stand) keeps its settle time
            self.state, self.entered_at = target, now
        self.history.append(transition)
        return transition

    def automatic(self, now: float, *, ramp_done: bool, stopped: bool = False) -> Transition | None:
        """Take the transition the schedule (or the end of the ramp, or `stopped`: both feet stand after the
        zero command) calls for now; None when none is due."""
        elapsed = self.time_in_state(now)
        passive_s, stand_s, rest_s = self.schedule.passive_s, self.schedule.stand_s, self.schedule.rest_s
        if self.state is State.RAMP and ramp_done:
            return self.request(Event.RAMP_DONE, now, "ramp reached the default pose")
        if self.state is State.STOP and stopped:
            return self.request(Event.STOPPED, now, "both feet stand after the zero command")
        if self.state is State.SIT and ramp_done:
            return self.request(Event.RAMP_DONE, now, "reached the rest pose")
        if self.state is State.REST and rest_s is not None and elapsed >= rest_s:
            return self.request(Event.DAMP, now, f"schedule: released after {rest_s:g} s at rest")
        if self.state is State.PASSIVE and passive_s is not None and elapsed >= passive_s:
            return self.request(Event.START, now, f"schedule: ramp after {passive_s:g} s passive")
        if (self.state is State.STAND and stand_s is not None and elapsed >= stand_s
                and not any(t.target is State.WALK for t in self.history)):
            return self.request(Event.WALK, now, f"schedule: walk after {stand_s:g} s standing")
        return None
