"""The state machine: only the documented transitions, DAMP final, the schedule's automatic steps."""

from __future__ import annotations

import pytest

from hiwalk.deploy.state_machine import EndReason, Event, Schedule, State, StateMachine


def walked_machine() -> StateMachine:
    machine = StateMachine(Schedule(passive_s=None, stand_s=None), now=0.0)
    for event, now in ((Event.CONNECTED, 0.0), (Event.START, 1.0), (Event.RAMP_DONE, 3.0), (Event.WALK, 4.0)):
        assert machine.request(event, now, "test") is not None
    return machine


def test_the_documented_path_reaches_walk_and_records_every_step():
    machine = walked_machine()
    assert machine.state is State.WALK
    assert [t.target for t in machine.history] == [State.PASSIVE, State.RAMP, State.STAND, State.WALK]
    assert machine.time_in_state(6.5) == pytest.approx(2.5)


@pytest.mark.parametrize("event", [Event.WALK, Event.RAMP_DONE, Event.STAND])
def test_passive_cannot_skip_the_ramp(event):
    machine = StateMachine(Schedule(), now=0.0)
    machine.request(Event.CONNECTED, 0.0, "test")
    assert machine.request(event, 0.1, "operator") is None
    assert machine.state is State.PASSIVE


def test_leaving_walk_ramps_back_to_stand():
    machine = walked_machine()
    assert machine.request(Event.STAND, 5.0, "operator").target is State.RAMP


@pytest.mark.parametrize("reason", list(EndReason))
def test_damp_is_reachable_from_every_state_keeps_its_reason_and_is_final(reason):
    for steps in range(5):
        machine = StateMachine(Schedule(), now=0.0)
        for event in (Event.CONNECTED, Event.START, Event.RAMP_DONE, Event.WALK)[:steps]:
            machine.request(event, 0.0, "test")
        assert machine.request(Event.DAMP, 1.0, "stop", reason).target is State.DAMP
        assert machine.end_reason is reason
        for event in Event:
            assert machine.request(event, 2.0, "again", EndReason.ERROR) is None
        assert machine.state is State.DAMP and machine.end_reason is reason


def test_the_schedule_ramps_then_walks_once():
    machine = StateMachine(Schedule(passive_s=0.5, stand_s=2.0), now=0.0)
    machine.request(Event.CONNECTED, 0.0, "test")
    assert machine.automatic(0.4, ramp_done=False) is None
    assert machine.automatic(0.5, ramp_done=False).target is State.RAMP
    assert machine.automatic(1.0, ramp_done=False) is None  # ramp not finished
    assert machine.automatic(2.5, ramp_done=True).target is State.STAND
    assert machine.automatic(4.4, ramp_done=False) is None
    assert machine.automatic(4.5, ramp_done=False).target is State.WALK
    machine.request(Event.STAND, 6.0, "operator")
    machine.automatic(8.0, ramp_done=True)
    assert machine.state is State.STAND
    # The operator's STAND holds: the schedule does not walk a second time.
    assert machine.automatic(20.0, ramp_done=False) is None


def test_a_manual_schedule_waits_for_the_operator():
    machine = StateMachine(Schedule(passive_s=None, stand_s=None), now=0.0)
    machine.request(Event.CONNECTED, 0.0, "test")
    assert machine.automatic(100.0, ramp_done=False) is None
    machine.request(Event.START, 100.0, "key r")
    machine.automatic(103.0, ramp_done=True)
    assert machine.automatic(200.0, ramp_done=False) is None
    assert machine.state is State.STAND
