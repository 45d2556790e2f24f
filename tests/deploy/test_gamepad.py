"""The gamepad's logic from synthetic input events (this machine has no /dev/uinput): chords, dead zone and
scaling, rate limit, deadman, e-stop, a pad that goes away, chords during the ramp; the mapping files."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from hiwalk.deploy.gamepad import (
    GAMEPADS,
    PAD_ALIVE,
    PAD_BACK,
    PAD_GONE,
    GamepadError,
    GamepadLogic,
    PadEvent,
    dead_zone,
    load_mapping,
    shipped_mappings,
)
from hiwalk.deploy.gamepad_reader import ReplayFeed
from hiwalk.deploy.state_machine import EndReason, Event, State

LOW, HIGH = np.array([-0.4, -0.3, -0.8]), np.array([0.8, 0.3, 0.8])
F710 = load_mapping("logitech-f710")
KEYS = {"LB": "BTN_TL", "RB": "BTN_TR", "A": "BTN_SOUTH", "B": "BTN_EAST", "BACK": "BTN_SELECT",
        "START": "BTN_START"}


class Pad:
    """A pad in hand: presses and pushes become the events its reader would hand over, at times given."""

    def __init__(self, mapping=F710) -> None:
        self.logic = GamepadLogic(mapping, LOW, HIGH)
        self.now = 0.0
        codes = (*KEYS.values(), "ABS_Z", "ABS_RZ", "ABS_X", "ABS_Y", "ABS_RX")
        self.feed([PadEvent(0.0, PAD_BACK, 1), *(PadEvent(0.0, code, 0) for code in codes)])  # its snapshot
        assert [n.kind for n in self.logic.update(0.0, State.CONNECT, False)[1]] == ["back"]

    def feed(self, events) -> None:
        self.logic.feed(events)

    def press(self, *buttons: str, value: int = 1) -> None:
        for button in buttons:
            self.now += 0.01
            if button in ("LT", "RT"):
                self.feed([PadEvent(self.now, "ABS_Z" if button == "LT" else "ABS_RZ", 255 * value)])
            else:
                self.feed([PadEvent(self.now, KEYS[button], value)])

    def release(self, *buttons: str) -> None:
        self.press(*buttons, value=0)

    def stick(self, code: str, raw: float) -> None:
        self.now += 0.01
        self.feed([PadEvent(self.now, code, raw)])

    def update(self, state: State, ending: bool = False, dt: float = 0.02, alive: bool = True):
        self.now += dt
        if alive:
            self.feed([PadEvent(self.now, PAD_ALIVE, 1)])
        return self.logic.update(self.now, state, ending)


def events(requests) -> list[Event]:
    return [r.event for r in requests]


@pytest.mark.parametrize(("chord", "state", "ending", "expected"), [
    (("LT", "RT", "START"), State.PASSIVE, False, [Event.START]),  # the ramp up
    (("LT", "RT", "START"), State.WALK, False, [Event.STAND]),  # stop to standing
    (("LT", "RT", "START"), State.STAND, False, []),
    (("LT", "RT", "LB"), State.STAND, False, [Event.WALK]),
    (("LT", "RT", "LB"), State.PASSIVE, False, []),
    (("LT", "RT", "LB"), State.REST, True, []),  # an ending session never walks again
    (("LT", "RT", "A"), State.STAND, False, [Event.END]),  # come to rest
    (("LT", "RT", "A"), State.WALK, False, [Event.END]),
    (("LT", "RT", "A"), State.STOP, True, []),  # already coming to rest: not a second END (a release)
    (("LT", "RT", "A"), State.REST, True, []),
    (("LT", "RT", "BACK"), State.REST, True, [Event.END]),  # release: DAMP
    (("LT", "RT", "BACK"), State.WALK, False, []),  # never released while walking
    (("LT", "RT", "BACK"), State.SIT, True, []),  # nor on the way down
])
def test_a_chord_asks_for_its_event_in_its_states_only(chord, state, ending, expected):
    pad = Pad()
    if state is State.WALK:
        pad.press("LB")  # walking: the deadman is held
    pad.press(*chord)
    requests, notes = pad.update(state, ending)
    assert events(requests) == expected
    # (walking, LT+RT with LB held completes the walk chord on the way: ignored, and recorded as such)
    assert notes[-1].kind == ("chord" if expected else "chord_ignored")


def test_a_chord_fires_once_on_the_press_that_completes_it_in_any_order():
    pad = Pad()
    pad.press("START", "LT")
    assert events(pad.update(State.PASSIVE)[0]) == []  # two of three held
    pad.press("RT")
    assert events(pad.update(State.PASSIVE)[0]) == [Event.START]
    assert events(pad.update(State.PASSIVE)[0]) == []  # held on: nothing more
    pad.release("START")
    pad.press("START")
    assert events(pad.update(State.PASSIVE)[0]) == [Event.START]  # pressed again: again


def test_a_chord_pressed_during_the_ramp_is_ignored_and_not_kept_for_later():
    pad = Pad()
    pad.press("LT", "RT", "LB")
    requests, notes = pad.update(State.RAMP)
    assert requests == [] and notes[0].kind == "chord_ignored" and "in ramp" in notes[0].detail
    assert events(pad.update(State.STAND)[0]) == []  # still held when the ramp ends: no walk
    pad.release("LB")
    pad.press("LB")
    assert events(pad.update(State.STAND)[0]) == [Event.WALK]


def test_dead_zone_takes_out_the_middle_and_rescales_the_rest():
    assert dead_zone(0.1, 0.1) == 0.0 and dead_zone(-0.05, 0.1) == 0.0
    assert dead_zone(0.55, 0.1) == pytest.approx(0.5) and dead_zone(-1.0, 0.1) == -1.0
    assert dead_zone(0.3, 0.0) == 0.3


def test_sticks_scale_into_the_command_limits_each_side():
    pad = Pad()
    pad.stick("ABS_Y", -32768)  # left stick full up: forward
    pad.stick("ABS_X", 32767)  # full right: vy negative
    pad.stick("ABS_RX", -3000)  # within the dead zone (0.1 of 32768)
    np.testing.assert_allclose(pad.logic.sticks(), [0.8, -0.3, 0.0], atol=1e-4)
    pad.stick("ABS_Y", 32767)  # full down: backwards, to the low limit
    pad.stick("ABS_RX", -32768)
    np.testing.assert_allclose(pad.logic.sticks(), [-0.4, -0.3, 0.8], atol=1e-4)


def test_the_command_follows_the_sticks_at_the_rate_limit_while_the_deadman_is_held():
    pad = Pad()
    pad.press("LT", "RT", "LB")
    assert events(pad.update(State.STAND)[0]) == [Event.WALK]
    pad.release("LT", "RT")
    pad.stick("ABS_Y", -32768)
    commands = []
    for _ in range(50):
        requests, _ = pad.update(State.WALK, dt=0.02)
        assert requests == []
        commands.append(pad.logic.command[0])
    steps = np.diff(commands)
    assert steps.max() <= F710.max_rate.vx * 0.02 + 1e-9  # 1 m/s/s: 0.02 m/s per 20 ms cycle
    assert commands[-1] == pytest.approx(0.8)  # full stick, reached after 0.8 s


def test_letting_go_of_the_deadman_stops_to_standing_with_a_zero_command():
    pad = Pad()
    pad.press("LT", "RT", "LB")
    pad.update(State.STAND)
    pad.release("LT", "RT")
    pad.stick("ABS_Y", -32768)
    for _ in range(40):
        pad.update(State.WALK)
    assert pad.logic.command[0] > 0.5
    pad.release("LB")
    requests, _ = pad.update(State.WALK)
    assert requests == [type(requests[0])(Event.STAND, "gamepad: deadman LB let go", EndReason.FINISHED)]
    assert not pad.logic.command.any()
    assert pad.update(State.STOP)[0] == []  # stopping: nothing more asked, and no DAMP ever
    pad.press("LB")  # held again while stopping or standing: walking needs the walk chord
    assert pad.update(State.STAND)[0] == [] and not pad.logic.command.any()


def test_the_estop_is_damp_at_once_in_every_state_but_damp():
    for state in (State.PASSIVE, State.RAMP, State.STAND, State.WALK, State.STOP, State.SIT, State.REST):
        pad = Pad()
        pad.press("B")
        requests, _ = pad.update(state, ending=state in (State.SIT, State.REST))
        assert requests[0].event is Event.DAMP and requests[0].end_reason is EndReason.INTERRUPT, state
    pad = Pad()
    pad.press("B")
    assert pad.update(State.DAMP)[0] == []


def test_a_pad_unplugged_mid_walk_ends_the_session_to_rest_and_a_pad_back_starts_nothing():
    pad = Pad()
    pad.press("LT", "RT", "LB")
    pad.update(State.STAND)
    pad.stick("ABS_Y", -32768)
    for _ in range(20):
        pad.update(State.WALK)
    pad.feed([PadEvent(pad.now, PAD_GONE, 0)])
    requests, notes = pad.update(State.WALK, alive=False)
    assert events(requests) == [Event.END] and "went away" in requests[0].cause
    assert [n.kind for n in notes] == ["lost"] and not pad.logic.command.any()
    for state in (State.STOP, State.SIT, State.REST):  # coming to rest, then holding: nothing more (no release)
        assert pad.update(state, ending=True, alive=False)[0] == []
    # back, with the deadman and the rest of the walk chord held: no chord until every button was seen up
    pad.feed([PadEvent(pad.now, PAD_BACK, 1), PadEvent(pad.now, "BTN_TL", 1), PadEvent(pad.now, "ABS_Z", 255),
              PadEvent(pad.now, "ABS_RZ", 255), PadEvent(pad.now, "ABS_Y", -32768)])
    requests, notes = pad.update(State.REST, ending=True)
    assert requests == [] and [n.kind for n in notes] == ["back"] and not pad.logic.command.any()
    pad.press("BACK")  # not armed yet: the release chord does nothing
    assert pad.update(State.REST, ending=True)[0] == []


def test_a_pad_that_says_nothing_for_its_timeout_is_lost():
    pad = Pad()
    pad.press("LT", "RT", "LB")
    pad.update(State.STAND)
    assert pad.update(State.WALK, dt=F710.timeout_s * 0.9, alive=False)[0] == []  # quiet, within the timeout
    requests, _ = pad.update(State.WALK, dt=F710.timeout_s * 0.2, alive=False)
    assert events(requests) == [Event.END] and "no word" in requests[0].cause


def test_the_shipped_mappings_load_and_differ_in_their_trigger_range():
    assert shipped_mappings() == ["logitech-f710", "xbox"]
    xbox = load_mapping("xbox")
    assert xbox.buttons["LT"].range == (0, 1023) and F710.buttons["LT"].range == (0, 255)
    assert F710.chords.stand == ["LT", "RT", "START"] and F710.chords.walk == ["LT", "RT", "LB"]
    assert F710.with_ranges({"ABS_Z": (0.0, 1023.0)}).buttons["LT"].range == (0.0, 1023.0)


@pytest.mark.parametrize(("change", "message"), [
    (lambda m: m["chords"].update(walk=["LT", "RT", "X"]), r"chords\.walk: unknown button 'X'"),
    (lambda m: m["chords"].update(rest=["LT", "RT", "B"]), r"chords\.rest: the e-stop button B may not be part"),
    (lambda m: m.update(deadman="B"), r"estop: the deadman and the e-stop must be different"),
    (lambda m: m["buttons"].update(LT={"axis": "ABS_Z"}), r"buttons\.LT\.axis: an axis button needs range"),
    (lambda m: m["axes"]["vx"].update(range=[5, 5]), r"axes\.vx\.range: expected \[low, high\]"),
    (lambda m: m.pop("timeout_s"), r"timeout_s: missing required field"),
])
def test_a_bad_mapping_file_is_one_line_naming_the_field(tmp_path, change, message):
    data = yaml.safe_load((GAMEPADS / "logitech-f710.yaml").read_text())
    change(data)
    path = tmp_path / "pad.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(GamepadError, match=f"^{path}: {message}"):
        load_mapping(str(path))


def test_an_unknown_mapping_names_the_shipped_ones():
    with pytest.raises(GamepadError, match=r"neither a shipped mapping \(logitech-f710, xbox\) nor a file"):
        load_mapping("ps5")


def test_a_replayed_stream_gives_its_events_on_the_session_clock(tmp_path):
    path = tmp_path / "events.jsonl"
    records = [{"t": 0.0, "kind": "transition"}, {"t": 0.0, "kind": "pad", "events": [[0.0, "PAD_BACK", 1]]},
               {"t": 0.5, "kind": "pad", "events": [[0.5, "BTN_TL", 1], [0.52, "BTN_TL", 0]]},
               {"t": 1.0, "kind": "pad", "events": [[1.0, "PAD_GONE", 0]]}]
    path.write_text("".join(json.dumps(r) + "\n" for r in records))
    feed = ReplayFeed.from_file(path)
    assert [e.code for e in feed.poll(0.1)] == [PAD_BACK, PAD_ALIVE]
    assert [e.code for e in feed.poll(0.51)] == ["BTN_TL", PAD_ALIVE]
    assert [e.code for e in feed.poll(2.0)] == ["BTN_TL", PAD_GONE]  # gone: no heartbeat after it


@pytest.mark.parametrize(("text", "message"), [
    ('{"kind": "pad", "events": [[0, "BTN_TL"]]}\n', r"line 1: events\[0\]: expected \[time, code, value\]"),
    ('{"kind": "pad", "events": 3}\n', "line 1: events: expected a list"),
    ('{"kind": "pad"\n', "line 1: not valid JSON"),
    ('{"kind": "transition"}\n', "no pad events"),
])
def test_a_bad_recorded_stream_is_one_line(tmp_path, text, message):
    path = tmp_path / "stream.jsonl"
    path.write_text(text)
    with pytest.raises(GamepadError, match=message):
        ReplayFeed.from_file(path)
