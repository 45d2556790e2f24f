"""Where the velocity command (vx, vy in m/s, wz in rad/s, base frame) comes from: fixed, script, keyboard,
gamepad (gamepad_reader.py).

A source is asked once per control cycle for the operator's state requests (the keyboard's and the gamepad's:
ramp, walk, stand, end, e-stop) and, while walking, for the command at the time since walking started; a script
may end the session at a time of its own. An operator source is attached to the loop once it is built: it may
read the loop's command bounds, record in its run folder and show a live status line (console.py).
"""

from __future__ import annotations

import contextlib
import csv
import os
import select
import sys
import termios
import tty
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, ClassVar

import numpy as np
from pydantic import Field, TypeAdapter, ValidationError, model_validator

from hiwalk.deploy.console import CommandError, CommandSource, OperatorRequest, StatusLine
from hiwalk.deploy.gamepad import GamepadOptions
from hiwalk.deploy.state_machine import EndReason, Event, StateMachine
from hiwalk.schema import Finite, Record, read_yaml, validated

if TYPE_CHECKING:
    from hiwalk.deploy.loop import DeployLoop

SCRIPT_COLUMNS = ("time", "vx", "vy", "wz")


class FixedCommand(CommandSource):
    def __init__(self, vx: float, vy: float, wz: float) -> None:
        self._command = np.array([vx, vy, wz], dtype=float)

    @classmethod
    def parse(cls, text: str) -> FixedCommand:
        """`--command vx,vy,wz`, e.g. "0.3,0,0"."""
        try:
            vx, vy, wz = _TEXT_NUMBERS.validate_python(text.split(","))
        except (ValidationError, ValueError):  # not numbers, or not three
            raise CommandError(f"--command {text!r}: expected three finite numbers vx,vy,wz (e.g. 0.3,0,0)") from None
        return cls(vx, vy, wz)

    def command(self, walk_time_s: float) -> np.ndarray:
        return self._command.copy()


class ScriptedCommand(CommandSource):
    """A piecewise-constant sequence: each row's command holds from its time until the next row's time.

    Before the first row's time the command is zero; after the last row the last command holds, unless the last
    row is a time alone ({time: 60} / [60] in YAML, `60` in CSV): the session ends at that time.
    """

    def __init__(self, times: np.ndarray, commands: np.ndarray, end_s: float | None = None) -> None:
        self.times, self.commands, self.end_s = times, commands, end_s

    @classmethod
    def from_file(cls, path: str | Path) -> ScriptedCommand:
        """YAML: a list of {time, vx, vy, wz} (or [time, vx, vy, wz]); CSV: that header, then rows."""
        path = Path(path)
        if not path.is_file():
            raise CommandError(f"{path}: no such command script (expected YAML or CSV: time, vx, vy, wz)")
        csv_file = path.suffix.lower() == ".csv"
        try:
            rows = _csv_rows(path) if csv_file else _yaml_rows(path)
        except (OSError, UnicodeDecodeError) as exc:
            raise CommandError(f"{path}: cannot read the command script ({exc})") from None
        first = 2 if csv_file else 1  # the row number of the first data row (a CSV has its header first)
        ends = [number for number, row in enumerate(rows) if row.model_fields_set == {"time"}]
        if ends and ends[0] != len(rows) - 1:
            raise CommandError(f"{path}: row {first + ends[0]}: a time alone ends the script, so it must be the "
                               "last row")
        end_s = rows.pop().time if ends else None
        if not rows:
            raise CommandError(f"{path}: no command rows (expected rows of time, vx, vy, wz)")
        times = np.array([row.time for row in rows] + ([end_s] if end_s is not None else []))
        bad = np.flatnonzero(np.diff(times) <= 0)
        if times[0] < 0 or bad.size:
            row = first if times[0] < 0 else first + int(bad[0]) + 1
            raise CommandError(f"{path}: row {row}: times must start >= 0 and increase, got {times.tolist()}")
        return cls(times[: len(rows)], np.array([[row.vx, row.vy, row.wz] for row in rows]), end_s)

    def command(self, walk_time_s: float) -> np.ndarray:
        row = int(np.searchsorted(self.times, walk_time_s, side="right")) - 1
        return np.zeros(3) if row < 0 else self.commands[row].copy()

    def finished(self, walk_time_s: float) -> bool:
        return self.end_s is not None and walk_time_s >= self.end_s


class _Row(Record):
    """A script row: the command from `time` on, or a time alone: the end."""

    time: Finite
    vx: Finite = 0.0
    vy: Finite = 0.0
    wz: Finite = 0.0

    @model_validator(mode="after")
    def _whole(self) -> _Row:
        if self.model_fields_set not in (set(SCRIPT_COLUMNS), {"time"}):
            raise ValueError(f"expected keys {', '.join(SCRIPT_COLUMNS)} (or time alone: the end), got "
                             f"{[key for key in SCRIPT_COLUMNS if key in self.model_fields_set]}")
        return self


_TEXT_NUMBERS = TypeAdapter(list[Annotated[float, Field(allow_inf_nan=False)]])  # lax: text is parsed


def _row(values: object, where: str, csv_text: bool = False) -> _Row:
    """A row given as a mapping, a list in column order or (`csv_text`) a CSV line's fields."""
    if isinstance(values, list) and len(values) in (1, len(SCRIPT_COLUMNS)):
        values = dict(zip(SCRIPT_COLUMNS, values, strict=False))  # a time alone: the first column
    if not isinstance(values, dict):
        raise CommandError(f"{where}: expected {{time, vx, vy, wz}} or [time, vx, vy, wz] (or a time alone: the "
                           f"end), got {values!r}")
    return validated(_Row, values, where, CommandError, strings=csv_text)


def _csv_rows(path: Path) -> list[_Row]:
    with path.open(newline="") as file:
        reader = csv.reader(file)
        header = [h.strip() for h in next(reader, [])]
        if tuple(header) != SCRIPT_COLUMNS:
            raise CommandError(f"{path}: row 1: expected the header {','.join(SCRIPT_COLUMNS)}, got {header}")
        rows = []
        for number, row in enumerate(reader, start=2):
            if not row:
                continue
            if len(row) not in (1, len(SCRIPT_COLUMNS)):
                raise CommandError(f"{path}: row {number}: expected 4 values (time, vx, vy, wz) or a time alone "
                                   f"(the end), got {row}")
            rows.append(_row(row, f"{path}: row {number}", csv_text=True))
    return rows


def _yaml_rows(path: Path) -> list[_Row]:
    data = read_yaml(path, CommandError)
    if not isinstance(data, list):
        raise CommandError(f"{path}: expected a list of rows {{time, vx, vy, wz}}, got {type(data).__name__}")
    return [_row(row, f"{path}: row {number}") for number, row in enumerate(data, start=1)]


class KeyboardCommand(CommandSource):
    """The terminal as a joystick: keys nudge the command and request state changes (see KEYS).

    The terminal goes to cbreak mode (keys arrive without Enter) and is restored by close().
    """

    STEP = 0.1
    KEYS: ClassVar[dict[str, str]] = {
        "w": "vx +0.1", "s": "vx -0.1", "a": "vy +0.1", "d": "vy -0.1", "q": "wz +0.1", "e": "wz -0.1",
        " ": "zero command", "r": "ramp to the default pose", "g": "walk", "h": "stand",
        "x": "end: come to rest (again: release, the motors brake)",
    }
    _NUDGES: ClassVar[dict[str, tuple[int, int]]] = {
        "w": (0, 1), "s": (0, -1), "a": (1, 1), "d": (1, -1), "q": (2, 1), "e": (2, -1)}
    _EVENTS: ClassVar[dict[str, Event]] = {
        "r": Event.START, "g": Event.WALK, "h": Event.STAND, "x": Event.END}

    def __init__(self, stream=sys.stdin) -> None:
        if not stream.isatty():
            raise CommandError("--command keyboard: stdin is not a terminal (run it in a terminal, or use "
                               "--command vx,vy,wz or --command FILE)")
        self._fd = stream.fileno()
        self._saved = termios.tcgetattr(self._fd)
        tty.setcbreak(self._fd)
        self._command = np.zeros(3)
        self._requests: list[OperatorRequest] = []
        self._open = True
        self._status: StatusLine | None = None

    def _read_keys(self) -> None:
        while self._open and select.select([self._fd], [], [], 0.0)[0]:
            try:
                data = os.read(self._fd, 1)
            except OSError as exc:  # EIO: the terminal hung up
                data, why = b"", f"the terminal is gone ({exc.strerror})"
            else:
                why = "stdin closed (end of file)"
            if not data:
                # Nobody can steer or stop the robot from here any more: a normal end, as SIGHUP is.
                self._open = False
                self._command[:] = 0.0
                self._requests.append(OperatorRequest(Event.END, f"keyboard: {why}", EndReason.HANGUP))
                return
            key = data.decode(errors="replace").lower()
            if key in self._NUDGES:
                axis, sign = self._NUDGES[key]
                self._command[axis] = round(self._command[axis] + sign * self.STEP, 6)
            elif key == " ":
                self._command[:] = 0.0
            elif key in self._EVENTS:
                self._requests.append(OperatorRequest(self._EVENTS[key], "operator key"))

    def command(self, walk_time_s: float) -> np.ndarray:
        self._read_keys()
        return self._command.copy()

    def operator_requests(self, machine: StateMachine, now: float) -> list[OperatorRequest]:
        self._read_keys()
        requests, self._requests = self._requests, []
        return requests

    def attach(self, loop: DeployLoop) -> None:
        self._status = StatusLine(loop, lambda: (self._command.copy(), []))
        self._status.start()

    def controls(self) -> str:
        return "keys: " + ", ".join(f"{'space' if k == ' ' else k} {what}" for k, what in self.KEYS.items())

    def close(self) -> None:
        if self._status is not None:
            self._status.stop()
        with contextlib.suppress(termios.error):  # the terminal is gone: nothing to restore
            termios.tcsetattr(self._fd, termios.TCSADRAIN, self._saved)




def command_source(spec: str, gamepad: GamepadOptions | None = None) -> CommandSource:
    """`--command`: "keyboard", "gamepad" (with `gamepad`'s device and mapping), a script file (.yaml, .yml,
    .csv) or "vx,vy,wz"."""
    if spec == "keyboard":
        return KeyboardCommand()
    if spec == "gamepad":
        from hiwalk.deploy.gamepad_reader import GamepadCommand

        return GamepadCommand.open(gamepad or GamepadOptions())
    if Path(spec).suffix.lower() in (".yaml", ".yml", ".csv"):
        return ScriptedCommand.from_file(spec)
    return FixedCommand.parse(spec)
