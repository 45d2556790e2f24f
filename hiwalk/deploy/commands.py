"""Where the velocity command (vx, vy in m/s, wz in rad/s, base frame) comes from: fixed, script, keyboard.

A source is asked once per control cycle with the time since walking started; the keyboard source also carries
the operator's state requests (ramp, walk, stand, end), and a script may end the session at a time of its own.
"""

from __future__ import annotations

import csv
import math
import os
import select
import sys
import termios
import tty
from abc import ABC, abstractmethod
from pathlib import Path
from typing import ClassVar

import numpy as np
import yaml

from hiwalk.deploy.state_machine import Event

SCRIPT_COLUMNS = ("time", "vx", "vy", "wz")


class CommandError(ValueError):
    """A command option or script that cannot be used; the message names the file or option and the field."""


class CommandSource(ABC):
    @abstractmethod
    def command(self, walk_time_s: float) -> np.ndarray:
        """(3,) vx, vy, wz for `walk_time_s` seconds after the policy started."""

    def operator_events(self) -> list[Event]:
        """State requests the operator made since the last call."""
        return []

    def finished(self, walk_time_s: float) -> bool:
        """The source has nothing more to say at `walk_time_s`: the session ends (comes to rest)."""
        return False

    def close(self) -> None:  # noqa: B027 (most sources hold nothing)
        """Give back what the source holds (the terminal)."""


class FixedCommand(CommandSource):
    def __init__(self, vx: float, vy: float, wz: float) -> None:
        self._command = np.array([vx, vy, wz], dtype=float)

    @classmethod
    def parse(cls, text: str) -> FixedCommand:
        """`--command vx,vy,wz`, e.g. "0.3,0,0"."""
        values = _numbers(text.split(","), f"--command {text!r}", text=True)
        if len(values) != 3:
            raise CommandError(f"--command {text!r}: expected three numbers vx,vy,wz (e.g. 0.3,0,0)")
        return cls(*values)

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
        ends = [number for number, row in enumerate(rows) if len(row) == 1]
        if ends and ends[0] != len(rows) - 1:
            raise CommandError(f"{path}: row {first + ends[0]}: a time alone ends the script, so it must be the "
                               "last row")
        end_s = rows.pop()[0] if ends else None
        if not rows:
            raise CommandError(f"{path}: no command rows (expected rows of time, vx, vy, wz)")
        times = np.array([row[0] for row in rows] + ([end_s] if end_s is not None else []))
        bad = np.flatnonzero(np.diff(times) <= 0)
        if times[0] < 0 or bad.size:
            row = first if times[0] < 0 else first + int(bad[0]) + 1
            raise CommandError(f"{path}: row {row}: times must start >= 0 and increase, got {times.tolist()}")
        table = np.array(rows, dtype=float)
        return cls(table[:, 0], table[:, 1:], end_s)

    def command(self, walk_time_s: float) -> np.ndarray:
        row = int(np.searchsorted(self.times, walk_time_s, side="right")) - 1
        return np.zeros(3) if row < 0 else self.commands[row].copy()

    def finished(self, walk_time_s: float) -> bool:
        return self.end_s is not None and walk_time_s >= self.end_s


def _numbers(items: list, where: str, text: bool = False) -> list[float]:
    """Numbers as YAML writes them (no booleans, no quoted strings), or with `text` as CSV text."""
    kinds = (str,) if text else (int, float)
    if any(isinstance(v, bool) or not isinstance(v, kinds) for v in items):
        raise CommandError(f"{where}: expected numbers, got {items!r}")
    try:
        values = [float(v) for v in items]
    except ValueError:
        raise CommandError(f"{where}: expected numbers, got {items!r}") from None
    if not all(math.isfinite(v) for v in values):
        raise CommandError(f"{where}: expected finite numbers, got {items!r}")
    return values


def _csv_rows(path: Path) -> list[list[float]]:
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
            rows.append(_numbers(row, f"{path}: row {number}", text=True))
    return rows


def _yaml_rows(path: Path) -> list[list[float]]:
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise CommandError(f"{path}: not valid YAML ({getattr(exc, 'problem', exc)})") from None
    if not isinstance(data, list):
        raise CommandError(f"{path}: expected a list of rows {{time, vx, vy, wz}}, got {type(data).__name__}")
    rows = []
    for number, row in enumerate(data, start=1):
        where = f"{path}: row {number}"
        if isinstance(row, dict):
            if set(row) not in (set(SCRIPT_COLUMNS), {"time"}):
                raise CommandError(f"{where}: expected keys {', '.join(SCRIPT_COLUMNS)} (or time alone: the end), "
                                   f"got {sorted(row, key=str)}")
            row = [row[key] for key in SCRIPT_COLUMNS if key in row]
        if not isinstance(row, list) or len(row) not in (1, len(SCRIPT_COLUMNS)):
            raise CommandError(f"{where}: expected {{time, vx, vy, wz}} or [time, vx, vy, wz] (or a time alone: "
                               f"the end), got {row!r}")
        rows.append(_numbers(row, where))
    return rows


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
        self._events: list[Event] = []

    def _read_keys(self) -> None:
        while select.select([self._fd], [], [], 0.0)[0]:
            key = os.read(self._fd, 1).decode(errors="replace").lower()
            if key in self._NUDGES:
                axis, sign = self._NUDGES[key]
                self._command[axis] = round(self._command[axis] + sign * self.STEP, 6)
            elif key == " ":
                self._command[:] = 0.0
            elif key in self._EVENTS:
                self._events.append(self._EVENTS[key])

    def command(self, walk_time_s: float) -> np.ndarray:
        self._read_keys()
        return self._command.copy()

    def operator_events(self) -> list[Event]:
        self._read_keys()
        events, self._events = self._events, []
        return events

    def close(self) -> None:
        termios.tcsetattr(self._fd, termios.TCSADRAIN, self._saved)


def command_source(spec: str) -> CommandSource:
    """`--command`: "keyboard", a script file (.yaml, .yml, .csv) or "vx,vy,wz"."""
    if spec == "keyboard":
        return KeyboardCommand()
    if Path(spec).suffix.lower() in (".yaml", ".yml", ".csv"):
        return ScriptedCommand.from_file(spec)
    return FixedCommand.parse(spec)
