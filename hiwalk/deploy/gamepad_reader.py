"""`--command gamepad`: the pad's events from Linux's input layer (python-evdev), or a recorded stream, into the
gamepad logic (gamepad.py) once per control cycle.

python-evdev reads the kernel's evdev interface directly: the kernel's own event names and raw values, a file
descriptor to wait on in a thread of our own, and ioctls that read the whole state of the pad (held keys, axis
values), which both resynchronise after the kernel drops events (SYN_DROPPED) and tell a pad that is still
there from one that is gone (a vanished device fails them). No display, no SDL, no ROS; it is what Booster's
deploy uses. The reader thread is the only one that touches the device: the loop's cycle drains a queue, runs
the logic and queues the events for PadRecorder, whose thread writes them to events.jsonl.

A recorded stream (`--gamepad FILE.jsonl`: a run's events.jsonl, or a file of the same "pad" records) replays
on the session clock instead: the same session again on the mock, and the tests' lockstep sessions.
"""

from __future__ import annotations

import collections
import contextlib
import glob
import json
import math
import os
import select
import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hiwalk.deploy.console import CommandError, CommandSource, OperatorRequest, StatusLine
from hiwalk.deploy.gamepad import (
    PAD_ALIVE,
    PAD_BACK,
    PAD_GONE,
    GamepadError,
    GamepadLogic,
    GamepadOptions,
    Mapping,
    PadEvent,
    load_mapping,
    stream_rows,
)
from hiwalk.deploy.state_machine import StateMachine
from hiwalk.deploy.telemetry import EVENTS_FILE, RunFolderError, read_jsonl
from hiwalk.extras import missing_extra

if TYPE_CHECKING:
    import numpy as np

    from hiwalk.deploy.loop import DeployLoop

JOYSTICKS = "/dev/input/by-id/*-event-joystick"  # udev's names for pads


class PadFeed(ABC):
    """Where the pad's events come from."""

    @abstractmethod
    def poll(self, elapsed: float) -> list[PadEvent]:
        """The events since the last poll, stamped in session seconds (`elapsed`: the session's time now), and
        a PAD_ALIVE at the last time the pad was known to be there."""

    def close(self) -> None:  # noqa: B027 (a replay holds nothing)
        """Stop reading and give the device back."""


class ReplayFeed(PadFeed):
    """A recorded stream: every [time, code, value] of the "pad" records of a JSONL file, given out when the
    session's clock reaches its time; the pad counts as there from its first event until a PAD_GONE."""

    def __init__(self, events: list[PadEvent]) -> None:
        self.events = sorted(events, key=lambda e: e.time)
        self._next = 0
        self._present = False

    @classmethod
    def from_file(cls, path: str | Path) -> ReplayFeed:
        path = Path(path)
        try:
            records = read_jsonl(path, skip_cut_last=False)
        except RunFolderError as exc:
            raise GamepadError(f"--gamepad {exc}") from None
        events: list[PadEvent] = []
        for number, record in records:
            if isinstance(record, dict) and record.get("kind") == "pad":
                events.extend(_stream_events(record.get("events"), f"{path}: line {number}"))
        if not events:
            raise GamepadError(f"{path}: no pad events (expected lines of {{\"kind\": \"pad\", \"events\": "
                               "[[time, code, value], ...]}}, as a run's events.jsonl records them)")
        return cls(events)

    def poll(self, elapsed: float) -> list[PadEvent]:
        start = self._next
        while self._next < len(self.events) and self.events[self._next].time <= elapsed:
            self._next += 1
        due = self.events[start:self._next]
        for event in due:
            self._present = event.code != PAD_GONE
        return [*due, PadEvent(elapsed, PAD_ALIVE, 1)] if self._present else due


def _stream_events(rows: Any, where: str) -> list[PadEvent]:
    if not isinstance(rows, list):
        raise GamepadError(f"{where}: events: expected a list of [time, code, value], got {type(rows).__name__}")
    events = []
    for index, row in enumerate(rows):
        ok = (isinstance(row, list) and len(row) == 3 and isinstance(row[1], str)
              and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                      for v in (row[0], row[2])))
        if not ok:
            raise GamepadError(f"{where}: events[{index}]: expected [time, code, value] (finite numbers and a "
                               f"name), got {row!r}")
        events.append(PadEvent(float(row[0]), row[1], float(row[2])))
    return events


class EvdevFeed(PadFeed):
    """The pad through python-evdev, read in a thread of its own.

    The thread waits on the device up to POLL_S at a time; when the pad says nothing it asks for the held keys
    (an ioctl: a vanished device fails it), so the pad is known to be there without events. A device that
    fails is PAD_GONE; the thread opens the same path again every REOPEN_S, and a device back is PAD_BACK and
    its whole state. Stamps are the monotonic clock's when read, turned into session seconds by poll().
    """

    POLL_S = 0.05
    REOPEN_S = 0.5

    def __init__(self, path: str, mapping: Mapping, open_device: Callable[[str], Any] | None = None) -> None:
        """`open_device`: evdev.InputDevice, or what stands in for it (a test's device, a benchmark's)."""
        from evdev import InputDevice, ecodes

        self.path, self._ecodes, self._open = path, ecodes, open_device or InputDevice
        self._names = {}
        for code in mapping.codes():
            number = ecodes.ecodes.get(code)
            if number is None or not code.startswith(("ABS_", "BTN_", "KEY_")):
                raise GamepadError(f"mapping {mapping.name}: {code} is not a Linux input event name (ABS_*, "
                                   "BTN_*, KEY_*)")
            self._names[(ecodes.EV_ABS if code.startswith("ABS_") else ecodes.EV_KEY, number)] = code
        try:
            self._device = self._open(path)
        except PermissionError:
            raise GamepadError(f"--gamepad {path}: permission denied (add this user to the 'input' group, or a "
                               "udev rule for the pad)") from None
        except OSError as exc:
            raise GamepadError(f"--gamepad {path}: cannot open it ({exc.strerror or exc})") from None
        capabilities = self._device.capabilities()
        offered = {(kind, number) for kind, numbers in capabilities.items()
                   for number in (n[0] if isinstance(n, tuple) else n for n in numbers)}
        missing = sorted(name for key, name in self._names.items() if key not in offered)
        if missing:
            name = self._device.name
            self._device.close()
            raise GamepadError(f"--gamepad {path} ({name}): has no {', '.join(missing)}, which mapping "
                               f"{mapping.name} reads (--gamepad-mapping: the file for this pad)")
        self.device_name = self._device.name
        self.ranges = {name: (float(info.min), float(info.max)) for (kind, number), name in self._names.items()
                       if kind == ecodes.EV_ABS
                       for info in [self._device.absinfo(number)]}
        self._queue: collections.deque[tuple[float, str, float]] = collections.deque()
        self._alive_at = time.monotonic()
        self._present = True
        self._snapshot()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="hiwalk-gamepad", daemon=True)
        self._thread.start()

    def _snapshot(self) -> None:
        """PAD_BACK and the value of every mapped code, as the device holds them now."""
        assert self._device is not None
        now = time.monotonic()
        held = set(self._device.active_keys())
        self._queue.append((now, PAD_BACK, 1.0))
        for (kind, number), name in self._names.items():
            value = self._device.absinfo(number).value if kind == self._ecodes.EV_ABS else float(number in held)
            self._queue.append((now, name, float(value)))

    def _name(self, kind: int, number: int) -> str:
        name = self._names.get((kind, number))
        if name is None:
            name = self._ecodes.bytype[kind].get(number, f"{kind}:{number}")
            name = name[0] if isinstance(name, (list, tuple)) else name
        return name

    def _run(self) -> None:
        ecodes = self._ecodes
        while not self._stop.is_set():
            if self._device is None:
                if self._stop.wait(self.REOPEN_S):
                    return
                try:
                    self._device = self._open(self.path)
                    self._snapshot()
                    self._present, self._alive_at = True, time.monotonic()
                except OSError:
                    self._device = None
                continue
            try:
                ready = select.select([self._device.fd], [], [], self.POLL_S)[0]
                if ready:
                    for event in self._device.read():
                        if event.type in (ecodes.EV_KEY, ecodes.EV_ABS):
                            self._queue.append((time.monotonic(), self._name(event.type, event.code),
                                                float(event.value)))
                        elif event.type == ecodes.EV_SYN and event.code == ecodes.SYN_DROPPED:
                            self._snapshot()  # the kernel's buffer overflowed: take the whole state again
                else:
                    self._device.active_keys()
                self._alive_at = time.monotonic()
            except BlockingIOError:
                continue
            except OSError:
                self._present = False
                self._queue.append((time.monotonic(), PAD_GONE, 0.0))
                with contextlib.suppress(OSError):
                    self._device.close()
                self._device = None

    def poll(self, elapsed: float) -> list[PadEvent]:
        now = time.monotonic()
        queue, events = self._queue, []
        while queue:
            stamp, code, value = queue.popleft()
            events.append(PadEvent(elapsed - (now - stamp), code, value))
        if self._present:
            events.append(PadEvent(elapsed - (now - self._alive_at), PAD_ALIVE, 1.0))
        return events

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
        if self._device is not None:
            self._device.close()


def find_gamepad() -> str:
    """The pad's evdev node: udev's joystick names first, else the first readable device with sticks and
    gamepad buttons."""
    from evdev import InputDevice, ecodes, list_devices

    named = sorted(glob.glob(JOYSTICKS))
    if named:
        return named[0]  # udev's link, not its target: a pad plugged back in may get another eventN
    for path in sorted(list_devices(writable=False)):
        try:
            with InputDevice(path) as device:
                capabilities = device.capabilities()
        except OSError:
            continue
        keys = capabilities.get(ecodes.EV_KEY, [])
        if ecodes.BTN_GAMEPAD in keys and ecodes.EV_ABS in capabilities:
            return path
    unreadable = [p for p in glob.glob("/dev/input/event*") if not os.access(p, os.R_OK)]
    hint = (f" ({len(unreadable)} input devices are not readable by this user: add it to the 'input' group)"
            if unreadable else "")
    raise GamepadError(f"--command gamepad: no gamepad found (looked for {JOYSTICKS} and input devices with "
                       f"sticks and gamepad buttons){hint}; plug one in, or name it: --gamepad /dev/input/eventN")


class PadRecorder:
    """The pad's events into the run's events.jsonl from a thread of its own, every PERIOD_S: the loop's cycle
    only queues them. It appends through a descriptor of its own, one write per record: O_APPEND keeps each
    record whole beside the loop's own records (each of those one write too)."""

    PERIOD_S = 0.1

    def __init__(self, folder: Path) -> None:
        self._fd = os.open(folder / EVENTS_FILE, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        self._batches: collections.deque[tuple[float, list[PadEvent]]] = collections.deque()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="hiwalk-pad-record", daemon=True)
        self._thread.start()

    def add(self, elapsed: float, events: list[PadEvent]) -> None:
        """The events one cycle took (at `elapsed` session seconds); recorded soon, in this order."""
        self._batches.append((elapsed, events))

    def _write(self) -> None:
        batches = []
        while self._batches:
            batches.append(self._batches.popleft())
        rows = stream_rows(e for _, events in batches for e in events)
        if rows:
            record = {"t": round(batches[0][0], 6), "wall": time.time(), "kind": "pad", "events": rows}
            os.write(self._fd, (json.dumps(record) + "\n").encode())

    def _run(self) -> None:
        while not self._stop.wait(self.PERIOD_S):
            self._write()

    def close(self) -> None:
        """Everything queued written, the descriptor closed."""
        self._stop.set()
        self._thread.join()
        self._write()
        os.close(self._fd)


class GamepadCommand(CommandSource):
    """The operator's pad: its events each cycle into GamepadLogic; every event recorded in events.jsonl."""

    def __init__(self, feed: PadFeed, mapping: Mapping, where: str) -> None:
        self.feed, self.mapping, self.where = feed, mapping, where
        self.logic: GamepadLogic | None = None
        self._loop: DeployLoop | None = None
        self._status: StatusLine | None = None
        self._recorder: PadRecorder | None = None

    @classmethod
    def open(cls, options: GamepadOptions) -> GamepadCommand:
        """The pad `options` name (or the one find_gamepad finds), or a recorded stream; CommandError in one
        line when the library, the device or the mapping is missing."""
        try:
            mapping = load_mapping(options.mapping)
            if options.device is not None and options.device.endswith(".jsonl"):
                return cls(ReplayFeed.from_file(options.device), mapping, f"replaying {options.device}")
            if missing := missing_extra("gamepad"):
                raise GamepadError(f"--command gamepad {missing}")
            feed = EvdevFeed(options.device or find_gamepad(), mapping)
            return cls(feed, mapping.with_ranges(feed.ranges), f"{feed.device_name} on {feed.path}")
        except GamepadError as exc:
            raise CommandError(str(exc)) from None

    def attach(self, loop: DeployLoop) -> None:
        self._loop = loop
        self.logic = GamepadLogic(self.mapping, loop.driver.command_low, loop.driver.command_high)
        self._recorder = PadRecorder(loop.log.folder)
        self._status = StatusLine(loop, self._describe)
        self._status.start()

    def _describe(self) -> tuple[np.ndarray | None, list[str]]:
        logic = self.logic
        if logic is None:
            return None, []
        warnings = [] if logic.present else [f"gamepad lost: {logic.lost_because}"]
        return logic.command.copy(), warnings

    def operator_requests(self, machine: StateMachine, now: float) -> list[OperatorRequest]:
        assert self.logic is not None and self._loop is not None and self._recorder is not None, \
            "attach() the gamepad to the loop first"
        elapsed = now - self._loop.started_at
        events = self.feed.poll(elapsed)
        self.logic.feed(events)
        self._recorder.add(elapsed, events)
        requests, notes = self.logic.update(elapsed, machine.state, machine.ending is not None)
        for note in notes:  # rare: a chord, the pad lost or back
            self._loop.log.event(elapsed, f"pad_{note.kind}", detail=note.detail, state=machine.state)
        return requests

    def command(self, walk_time_s: float) -> np.ndarray:
        assert self.logic is not None
        return self.logic.command.copy()

    def controls(self) -> str:
        m = self.mapping
        chords = ", ".join(f"{chord} {'+'.join(getattr(m.chords, chord))}" for chord in ("stand", "walk", "rest",
                                                                                          "release"))
        return (f"gamepad {m.name} ({self.where}): {chords}; hold {m.deadman} to walk (let go: stop standing); "
                f"{m.estop}: emergency stop (DAMP); sticks: {m.axes.vx.code}/{m.axes.vy.code} vx/vy, "
                f"{m.axes.wz.code} yaw")

    def close(self) -> None:
        if self._status is not None:
            self._status.stop()
        self.feed.close()
        if self._recorder is not None:
            self._recorder.close()
