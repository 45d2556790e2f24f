"""The evdev reader's thread over a stand-in device (no /dev/uinput here): the state it starts from, events named
as the mapping names them, a device that vanishes (PAD_GONE) and one that comes back (PAD_BACK and its state)."""

from __future__ import annotations

import errno
import os
import threading
import time
from collections import namedtuple
from typing import ClassVar

import pytest
from evdev import ecodes

from hiwalk.deploy.gamepad import PAD_ALIVE, PAD_BACK, PAD_GONE, GamepadError, load_mapping
from hiwalk.deploy.gamepad_reader import EvdevFeed

F710 = load_mapping("logitech-f710")
AbsInfo = namedtuple("AbsInfo", "value min max fuzz flat resolution")
Event = namedtuple("Event", "type code value")
WAIT_S = 30.0  # a bound on waiting for the reader thread, never reached unless it is broken


class StandInPad:
    """What the reader uses of evdev.InputDevice; `plugged` False makes every call fail as a vanished device's."""

    plugged = True
    opened: ClassVar[list[StandInPad]] = []

    def __init__(self, path: str) -> None:
        if not StandInPad.plugged:
            raise FileNotFoundError(errno.ENOENT, "No such file or directory", path)
        self.name, self.path = "Stand-in F710", path
        self._read_end, self._write_end = os.pipe()
        self.fd = self._read_end
        self.pending: list[Event] = []
        self.held = [ecodes.BTN_TL]  # the deadman held when opened
        self.read_done = threading.Event()
        StandInPad.opened.append(self)

    def capabilities(self):
        codes = [ecodes.ecodes[c] for c in F710.codes()]
        return {ecodes.EV_KEY: [c for c in codes if c >= 0x100],
                ecodes.EV_ABS: [(c, self.absinfo(c)) for c in codes if c < 0x100]}

    def absinfo(self, code: int) -> AbsInfo:
        self._check()
        trigger = code in (ecodes.ABS_Z, ecodes.ABS_RZ)
        return AbsInfo(0, 0, 1023, 0, 0, 0) if trigger else AbsInfo(-20, -32768, 32767, 16, 128, 0)

    def active_keys(self) -> list[int]:
        self._check()
        return list(self.held)

    def send(self, *events: Event) -> None:
        self.pending.extend(events)
        os.write(self._write_end, b"x")

    def read(self):
        os.read(self._read_end, 64)
        self._check()
        events, self.pending = self.pending, []
        self.read_done.set()
        return iter(events)

    def _check(self) -> None:
        if not StandInPad.plugged:
            raise OSError(errno.ENODEV, "No such device")

    def unplug(self) -> None:
        StandInPad.plugged = False
        os.write(self._write_end, b"x")  # a vanished device's descriptor reads as ready, and fails

    def close(self) -> None:
        for fd in (self._read_end, self._write_end):
            os.close(fd)


@pytest.fixture
def pad():
    StandInPad.plugged, StandInPad.opened = True, []
    feed = EvdevFeed("/dev/input/event7", F710, open_device=StandInPad)
    feed.REOPEN_S = 0.01
    yield feed, StandInPad.opened[0]
    feed.close()


def codes_until(feed: EvdevFeed, code: str) -> list[str]:
    """Every code the feed gives until `code` has come (the reader thread's own time: bounded by WAIT_S)."""
    seen: list[str] = []
    deadline = time.monotonic() + WAIT_S
    while code not in seen:
        assert time.monotonic() < deadline, f"no {code} from the reader thread within {WAIT_S:g} s: {seen}"
        time.sleep(0.005)
        seen += [e.code for e in feed.poll(0.0) if e.code != PAD_ALIVE]
    return seen


def test_the_reader_starts_from_the_pads_state_and_names_events_as_the_mapping(pad):
    feed, device = pad
    first = feed.poll(1.0)
    assert first[0].code == PAD_BACK and first[-1].code == PAD_ALIVE
    state = {e.code: e.value for e in first[1:-1]}
    assert state["BTN_TL"] == 1.0 and state["BTN_EAST"] == 0.0 and state["ABS_Y"] == -20
    assert feed.ranges["ABS_Z"] == (0.0, 1023.0)  # the device's, not the mapping file's 0..255
    assert all(e.time <= 1.0 for e in first)  # stamped in session seconds, at or before the poll
    device.send(Event(ecodes.EV_KEY, ecodes.BTN_SOUTH, 1), Event(ecodes.EV_ABS, ecodes.ABS_Y, -30000),
                Event(ecodes.EV_KEY, ecodes.BTN_THUMBL, 1), Event(ecodes.EV_SYN, ecodes.SYN_REPORT, 0))
    assert device.read_done.wait(WAIT_S)
    codes = [e.code for e in feed.poll(2.0) if e.code != PAD_ALIVE]
    assert codes == ["BTN_SOUTH", "ABS_Y", "BTN_THUMBL"]  # unmapped codes too (recorded), by their kernel name


def test_a_vanished_device_is_gone_and_one_plugged_back_is_back_with_its_state(pad):
    feed, device = pad
    feed.poll(0.0)
    device.unplug()
    assert codes_until(feed, PAD_GONE) == [PAD_GONE]
    assert all(e.code != PAD_ALIVE for e in feed.poll(0.0))  # gone: no heartbeat
    StandInPad.plugged = True
    back = codes_until(feed, "ABS_RX")
    assert back[0] == PAD_BACK and set(back[1:]) == F710.codes()


def test_a_device_without_the_mappings_codes_is_refused_in_one_line(monkeypatch):
    StandInPad.plugged = True
    monkeypatch.setattr(StandInPad, "capabilities", lambda self: {ecodes.EV_KEY: [ecodes.BTN_SOUTH]})
    with pytest.raises(GamepadError, match=r"^--gamepad /dev/input/event7 \(Stand-in F710\): has no ABS_RX, "):
        EvdevFeed("/dev/input/event7", F710, open_device=StandInPad)


def test_without_evdev_the_gamepad_is_one_line_naming_the_extra(monkeypatch):
    from importlib.util import find_spec

    import hiwalk.extras
    from hiwalk.deploy.console import CommandError
    from hiwalk.deploy.gamepad import GamepadOptions
    from hiwalk.deploy.gamepad_reader import GamepadCommand

    monkeypatch.setattr(hiwalk.extras, "find_spec", lambda name: None if name == "evdev" else find_spec(name))
    with pytest.raises(CommandError, match=r"^--command gamepad needs evdev, not installed here: "
                                           r"pip install 'hiwalk\[gamepad\]'$"):
        GamepadCommand.open(GamepadOptions("/dev/input/event3"))
