"""The gamepad as the operator: a mapping file, and the pure logic from timestamped pad events to a velocity
command and the session's state requests.

The logic has no I/O and no clock of its own: `GamepadLogic.feed` takes the pad's events (kernel input event
names and raw values, stamped in session seconds) in order, `update(now, state, ending)` says what the operator
asks now. What each button does in each state (docs/deploy.md, "Driving with a gamepad"):

- the e-stop button, seen held in any state: DAMP at once;
- chords fire on the press that completes them, and only in the states named in CHORD_STATES;
- walking needs the deadman held: let go, and WALK stops to standing (STOP, RAMP, STAND), never DAMP;
- a pad that goes away (the device errors, or no word from it for `timeout_s`) is an END: zero command, come to
  rest and hold there; once lost, no chord fires until every button has been let go (a pad coming back with a
  button held starts nothing), and walking needs the walk chord again, which an ending session refuses.

Sticks give vx, vy, wz: each axis normalised to [-1, 1], a dead zone taken out and the rest rescaled to [0, 1],
scaled into the command limits (low for a negative push, high for a positive one), and slewed at `max_rate`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, NamedTuple

import numpy as np
from pydantic import Field, Strict, model_validator

from hiwalk.deploy.command_names import DEFAULT_MAPPING, GAMEPADS, shipped_mappings
from hiwalk.deploy.console import OperatorRequest
from hiwalk.deploy.state_machine import EndReason, Event, State
from hiwalk.schema import Name, Pair, Positive, Record, invalid, read_yaml, validated

COMMAND_AXES = ("vx", "vy", "wz")
CHORDS = ("stand", "walk", "rest", "release")
# The states in which each chord asks for its event; elsewhere it is ignored (and recorded as ignored). A STOP
# only counts while it stops to stand, not to end (`ending`): see GamepadLogic._chord_request.
CHORD_STATES: dict[str, tuple[tuple[State, ...], Event]] = {
    "stand": ((State.PASSIVE, State.WALK), Event.START),  # PASSIVE: the ramp up; WALK: stop to standing
    "walk": ((State.STAND,), Event.WALK),
    "rest": ((State.PASSIVE, State.RAMP, State.STAND, State.WALK, State.STOP), Event.END),
    "release": ((State.PASSIVE, State.REST), Event.END),
}
# A pad that goes away ends the session from these states (to rest, or DAMP from PASSIVE's zero torque).
LOST_ENDS = (State.PASSIVE, State.RAMP, State.STAND, State.WALK, State.STOP)
# Device events the pad's reader adds to the kernel's: the pad answered (not recorded: it says nothing), the
# device went away, the device is there (again).
PAD_ALIVE, PAD_GONE, PAD_BACK = "PAD_ALIVE", "PAD_GONE", "PAD_BACK"


class GamepadError(ValueError):
    """A mapping file, a recorded stream or a pad that cannot be used; one line naming it."""


@dataclass(frozen=True)
class GamepadOptions:
    """--gamepad and --gamepad-mapping."""

    device: str | None = None  # an evdev node (/dev/input/eventN), a recorded stream (.jsonl); None: find the pad
    mapping: str = DEFAULT_MAPPING  # a shipped mapping's name or a mapping file


class PadEvent(NamedTuple):
    time: float  # session seconds
    code: str  # the kernel's name (ABS_X, BTN_TL) or PAD_ALIVE / PAD_GONE / PAD_BACK
    value: float  # raw


# ----------------------------------------------------------------------------------------------------------------
# The mapping file


class AxisMap(Record):
    code: Name
    range: Pair
    invert: Annotated[bool, Strict()] = False

    @model_validator(mode="after")
    def _span(self) -> AxisMap:
        if not self.range[0] < self.range[1]:
            raise invalid(f"expected [low, high] with low < high, got {list(self.range)}", "range")
        return self

    def normalised(self, raw: float) -> float:
        """The raw value as a push in [-1, 1] (positive: the command axis's positive direction)."""
        low, high = self.range
        push = min(max((2.0 * raw - low - high) / (high - low), -1.0), 1.0)
        return -push if self.invert else push


class ButtonMap(Record):
    """A key (BTN_TL), or an axis (a trigger) pressed past `above` of its range."""

    key: Name | None = None
    axis: Name | None = None
    range: Pair | None = None
    above: Annotated[float, Strict(), Field(gt=0, lt=1)] | None = None

    @model_validator(mode="after")
    def _one_kind(self) -> ButtonMap:
        if (self.key is None) == (self.axis is None):
            raise ValueError("expected either key: CODE or axis: CODE with range and above")
        if self.axis is not None and (self.range is None or self.above is None):
            raise invalid("an axis button needs range: [low, high] and above: 0..1", "axis")
        if self.range is not None and not self.range[0] < self.range[1]:
            raise invalid(f"expected [low, high] with low < high, got {list(self.range)}", "range")
        return self

    @property
    def code(self) -> str:
        return self.key if self.key is not None else self.axis  # type: ignore[return-value]

    def pressed(self, raw: float) -> bool:
        if self.key is not None:
            return raw != 0  # 1 pressed, 2 autorepeat
        assert self.range is not None and self.above is not None
        low, high = self.range
        return (raw - low) / (high - low) > self.above


class Axes(Record):
    vx: AxisMap
    vy: AxisMap
    wz: AxisMap


class Chords(Record):
    stand: Annotated[list[Name], Field(min_length=2)]
    walk: Annotated[list[Name], Field(min_length=2)]
    rest: Annotated[list[Name], Field(min_length=2)]
    release: Annotated[list[Name], Field(min_length=2)]


class Rates(Record):
    vx: Positive
    vy: Positive
    wz: Positive


class Mapping(Record):
    """A pad's layout (axes, buttons) and what the operator does with it (chords, deadman, e-stop)."""

    name: Name
    axes: Axes
    buttons: dict[Name, ButtonMap]
    chords: Chords
    deadman: Name
    estop: Name
    dead_zone: Annotated[float, Strict(), Field(ge=0, lt=0.9)]
    max_rate: Rates
    timeout_s: Positive

    @model_validator(mode="after")
    def _names(self) -> Mapping:
        for chord in CHORDS:
            buttons = getattr(self.chords, chord)
            unknown = [b for b in buttons if b not in self.buttons]
            if unknown:
                raise invalid(f"unknown button {unknown[0]!r} (buttons: {', '.join(self.buttons)})", "chords", chord)
            if self.estop in buttons:
                raise invalid(f"the e-stop button {self.estop} may not be part of a chord", "chords", chord)
        sets = [frozenset(getattr(self.chords, chord)) for chord in CHORDS]
        if len(set(sets)) < len(sets):
            raise invalid("two chords with the same buttons", "chords")
        for field in ("deadman", "estop"):
            if getattr(self, field) not in self.buttons:
                raise invalid(f"unknown button {getattr(self, field)!r} (buttons: {', '.join(self.buttons)})",
                              field)
        if self.deadman == self.estop:
            raise invalid("the deadman and the e-stop must be different buttons", "estop")
        codes = [axis.code for axis in (self.axes.vx, self.axes.vy, self.axes.wz)]
        if len(set(codes)) < len(codes):
            raise invalid(f"two command axes read the same stick axis ({codes})", "axes")
        return self

    def codes(self) -> set[str]:
        """Every input event code the mapping reads."""
        return {*(getattr(self.axes, a).code for a in COMMAND_AXES), *(b.code for b in self.buttons.values())}

    def with_ranges(self, ranges: dict[str, tuple[float, float]]) -> Mapping:
        """The mapping with the raw ranges the device reports for its axes (code -> (min, max))."""
        axes = {a: getattr(self.axes, a) for a in COMMAND_AXES}
        axes = {a: m.model_copy(update={"range": ranges.get(m.code, m.range)}) for a, m in axes.items()}
        buttons = {n: b.model_copy(update={"range": ranges[b.axis]}) if b.axis in ranges else b
                   for n, b in self.buttons.items()}
        return self.model_copy(update={"axes": Axes(**axes), "buttons": buttons})


def load_mapping(spec: str | Path = DEFAULT_MAPPING) -> Mapping:
    """`--gamepad-mapping`: a shipped mapping's name (shipped_mappings) or a YAML file."""
    text = str(spec)
    if text in shipped_mappings():
        path = Path(str(GAMEPADS / f"{text}.yaml"))
    else:
        path = Path(text)
        if not path.is_file():
            raise GamepadError(f"--gamepad-mapping {text}: neither a shipped mapping ({', '.join(shipped_mappings())})"
                               " nor a file")
    data = read_yaml(path, GamepadError)
    if not isinstance(data, dict):
        raise GamepadError(f"{path}: expected a mapping of name, axes, buttons, chords, ..., got "
                           f"{type(data).__name__}")
    return validated(Mapping, data, path, GamepadError)


# ----------------------------------------------------------------------------------------------------------------
# The logic


def dead_zone(push: float, zone: float) -> float:
    """0 within `zone` of the middle; beyond it rescaled so that the zone's edge is 0 and full travel is 1:
    sign(p) (|p| - z) / (1 - z)."""
    if abs(push) <= zone:
        return 0.0
    return math.copysign((abs(push) - zone) / (1.0 - zone), push)


@dataclass(frozen=True)
class Note:
    """Something the pad did that the run's events record: a chord, a chord ignored, the pad lost or back."""

    kind: str  # "chord", "chord_ignored", "lost", "back"
    detail: str


class GamepadLogic:
    """The pad's state from its events, and what it asks of the session; pure (see the module's docstring)."""

    def __init__(self, mapping: Mapping, low: np.ndarray, high: np.ndarray) -> None:
        self.mapping = mapping
        self.low, self.high = np.asarray(low, float), np.asarray(high, float)
        # Plain numbers, read once: the logic runs every cycle in the loop's time.
        self._dead_zone = mapping.dead_zone
        self._rates = [getattr(mapping.max_rate, a) for a in COMMAND_AXES]
        self._sticks_map = [(axis.code, axis.normalised, min(float(lo), 0.0), max(float(hi), 0.0))
                            for axis, lo, hi in zip((getattr(mapping.axes, a) for a in COMMAND_AXES), self.low,
                                                    self.high, strict=True)]
        self._by_code: dict[str, list[tuple[str, Callable[[float], bool]]]] = {}
        for name, button in mapping.buttons.items():
            self._by_code.setdefault(button.code, []).append((name, button.pressed))
        self._button_count = len(mapping.buttons)
        self._chords = {chord: frozenset(getattr(mapping.chords, chord)) for chord in CHORDS}
        self.raw: dict[str, float] = {}
        self.held: set[str] = set()
        self.present = False  # the pad has been heard from and not lost since
        self.lost_because = "no word from the pad yet"  # why it counts as lost while not present
        self.armed = False  # chords fire: every button has been reported up since the pad appeared
        self._seen_up: set[str] = set()
        self.heard_at = -math.inf
        self._command = [0.0, 0.0, 0.0]
        self._updated_at: float | None = None
        self._fired: list[str] = []  # chords completed since the last update
        self._notes: list[Note] = []

    # -- events ---------------------------------------------------------------------------------------------------
    def feed(self, events: Iterable[PadEvent]) -> None:
        """Take the pad's events, in order."""
        for time, code, value in events:
            if time > self.heard_at:
                self.heard_at = time
            if code == PAD_GONE:
                self._lose(time, "the device went away")
                continue
            if code == PAD_BACK or not self.present:
                self._appear(time, code == PAD_BACK)
            if code in (PAD_BACK, PAD_ALIVE):
                continue
            self.raw[code] = value
            for name, pressed in self._by_code.get(code, ()):
                self._button(name, pressed(value))

    def _appear(self, time: float, device_back: bool) -> None:
        if device_back and self.present:
            return
        if not self.present:
            self.present = True
            self.raw.clear()
            self.held.clear()
            self._seen_up.clear()
            self.armed = False
            self._notes.append(Note("back", f"the pad answers at {time:.3f} s; chords fire once every "
                                            "button is seen up"))

    def _lose(self, time: float, why: str) -> None:
        if self.present:
            self.present, self.lost_because = False, why
            self.held.clear()
            self.armed = False
            self._notes.append(Note("lost", f"{why} at {time:.3f} s"))

    def _button(self, name: str, pressed: bool) -> None:
        if not pressed:
            self.held.discard(name)
            self._seen_up.add(name)
            self.armed = self.armed or (not self.held and len(self._seen_up) == self._button_count)
            return
        if name in self.held:
            return
        self.held.add(name)
        if not self.armed:
            return
        for chord, buttons in self._chords.items():
            if name in buttons and buttons <= self.held:
                self._fired.append(chord)

    # -- what the operator asks -----------------------------------------------------------------------------------
    def update(self, now: float, state: State, ending: bool) -> tuple[list[OperatorRequest], list[Note]]:
        """The requests for the session in `state` (`ending`: coming to rest, not stopping to stand) at `now`,
        and what to record; `command` holds the velocity command from here on."""
        if self.present and now - self.heard_at > self.mapping.timeout_s:
            self._lose(now, f"no word from the pad for {self.mapping.timeout_s:g} s")
        requests: list[OperatorRequest] = []
        estop = self.mapping.estop
        if estop in self.held and state is not State.DAMP:
            requests.append(OperatorRequest(Event.DAMP, f"gamepad: emergency stop ({estop})", EndReason.INTERRUPT))
        for chord in self._fired:
            request = self._chord_request(chord, state, ending)
            if request is None:
                self._notes.append(Note("chord_ignored", f"{chord} ({'+'.join(getattr(self.mapping.chords, chord))})"
                                                         f" in {state.value}"))
            else:
                self._notes.append(Note("chord", chord))
                requests.append(request)
        self._fired.clear()
        walking = state is State.WALK and self.present and self.mapping.deadman in self.held
        if not requests:  # (a chord or the e-stop already stops or ends what the pad's state would)
            if not self.present and state in LOST_ENDS and not (state is State.STOP and ending):
                requests.append(OperatorRequest(Event.END, f"gamepad lost: {self.lost_because}"))
            elif state is State.WALK and not walking:
                requests.append(OperatorRequest(Event.STAND, f"gamepad: deadman {self.mapping.deadman} let go"))
        self._slew(now, walking)
        notes, self._notes = self._notes, []
        return requests, notes

    def _chord_request(self, chord: str, state: State, ending: bool) -> OperatorRequest | None:
        states, event = CHORD_STATES[chord]
        if state not in states or (state is State.STOP and ending):
            return None
        if chord == "stand" and state is State.WALK:
            event = Event.STAND
        if chord == "walk" and self.mapping.deadman not in self.held:
            return None
        return OperatorRequest(event, f"gamepad: {chord} ({'+'.join(getattr(self.mapping.chords, chord))})")

    def sticks(self) -> np.ndarray:
        """vx, vy, wz the sticks ask for now: dead zone, then scaled into [low, high]."""
        return np.array(self._sticks())

    def _sticks(self) -> list[float]:
        # Plain floats: three numbers, every cycle, in the loop's time (numpy's per-call cost is larger).
        wanted = []
        for code, normalised, low, high in self._sticks_map:
            raw = self.raw.get(code)
            push = 0.0 if raw is None else dead_zone(normalised(raw), self._dead_zone)
            wanted.append(push * high if push >= 0 else -push * low)
        return wanted

    @property
    def command(self) -> np.ndarray:
        """The velocity command (vx, vy, wz) as of the last update."""
        return np.array(self._command)

    def _slew(self, now: float, walking: bool) -> None:
        dt = 0.0 if self._updated_at is None else max(now - self._updated_at, 0.0)
        self._updated_at = now
        if not walking:
            self._command[:] = (0.0, 0.0, 0.0)
            return
        command = self._command
        for axis, wanted in enumerate(self._sticks()):
            step = self._rates[axis] * dt
            command[axis] += min(max(wanted - command[axis], -step), step)


def stream_rows(events: Iterable[PadEvent]) -> list[list[float | str]]:
    """Events as a run's events.jsonl records them: [time, code, value] (the heartbeat left out)."""
    return [[round(e.time, 4), e.code, e.value] for e in events if e.code != PAD_ALIVE]

