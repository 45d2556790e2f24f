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


def test_leaving_walk_stops_stepping_then_ramps_back_to_stand():
    machine = walked_machine()
    assert machine.request(Event.STAND, 5.0, "operator").target is State.STOP
    assert machine.automatic(6.0, ramp_done=False, stopped=False) is None
    assert machine.automatic(6.2, ramp_done=False, stopped=True).target is State.RAMP
    assert machine.automatic(8.0, ramp_done=True).target is State.STAND
    assert machine.ending is None and machine.request(Event.WALK, 9.0, "operator").target is State.WALK


def test_an_end_while_stopping_to_stand_becomes_the_end_and_releases_nothing():
    machine = walked_machine()
    machine.request(Event.STAND, 5.0, "operator")
    became = machine.request(Event.END, 5.5, "operator", EndReason.INTERRUPT)
    assert (became.source, became.target) == (State.STOP, State.STOP) and machine.ending is EndReason.INTERRUPT
    assert machine.time_in_state(6.0) == pytest.approx(1.0)  # the stop's settle time runs on
    assert machine.automatic(6.2, ramp_done=False, stopped=True).target is State.SIT
    assert machine.request(Event.STAND, 6.5, "operator") is None  # no way back to standing from the end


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
    machine.automatic(7.0, ramp_done=False, stopped=True)
    machine.automatic(9.0, ramp_done=True)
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


def ending_machine(rest_s: float | None = 2.0) -> StateMachine:
    machine = StateMachine(Schedule(passive_s=None, stand_s=None, rest_s=rest_s), now=0.0)
    for event, now in ((Event.CONNECTED, 0.0), (Event.START, 1.0), (Event.RAMP_DONE, 3.0), (Event.WALK, 4.0)):
        machine.request(event, now, "test")
    return machine


def test_a_normal_end_comes_to_rest_before_the_motors_brake():
    machine = ending_machine()
    assert machine.request(Event.END, 10.0, "duration over").target is State.STOP
    assert machine.automatic(10.5, ramp_done=False, stopped=False) is None  # the feet are not down yet
    assert machine.automatic(11.0, ramp_done=False, stopped=True).target is State.SIT
    assert machine.automatic(12.0, ramp_done=False) is None  # still sitting down
    assert machine.automatic(15.0, ramp_done=True).target is State.REST
    assert machine.automatic(16.9, ramp_done=True) is None  # resting: 2 s before the release
    assert machine.automatic(17.0, ramp_done=True).target is State.DAMP
    assert machine.end_reason is EndReason.FINISHED


def test_a_second_end_releases_the_robot_and_keeps_the_reason_of_the_first():
    machine = ending_machine(rest_s=None)
    machine.request(Event.END, 10.0, "SIGTERM", EndReason.TERMINATE)
    machine.automatic(11.0, ramp_done=False, stopped=True)
    machine.automatic(15.0, ramp_done=True)
    assert machine.automatic(1e6, ramp_done=True) is None  # manual: the hold lasts until released
    assert machine.request(Event.END, 1e6, "key x").target is State.DAMP
    assert machine.end_reason is EndReason.TERMINATE


@pytest.mark.parametrize(("steps", "first"), [(1, State.DAMP), (2, State.SIT), (3, State.SIT), (4, State.STOP)])
def test_an_end_starts_where_the_robot_is(steps, first):
    machine = StateMachine(Schedule(), now=0.0)
    for event in (Event.CONNECTED, Event.START, Event.RAMP_DONE, Event.WALK)[:steps]:
        machine.request(event, 0.0, "test")
    assert machine.request(Event.END, 1.0, "operator").target is first


def test_a_trip_while_coming_to_rest_still_damps_at_once_as_a_trip():
    machine = ending_machine()
    machine.request(Event.END, 10.0, "duration over")
    machine.automatic(11.0, ramp_done=False, stopped=True)
    assert machine.request(Event.DAMP, 11.5, "safety: tilt", EndReason.SAFETY).target is State.DAMP
    assert machine.end_reason is EndReason.SAFETY


def test_every_end_reason_has_an_exit_code_and_the_codes_are_distinct():
    from hiwalk.deploy.session import EXIT_CODES
    from hiwalk.deploy.state_machine import ExitCode

    assert {reason.name for reason in EndReason} <= {code.name for code in ExitCode}
    assert {reason.value for reason in EndReason} <= set(EXIT_CODES)
    assert len(set(EXIT_CODES.values())) == len(EXIT_CODES)
    assert EXIT_CODES["interrupt"] == 130 and EXIT_CODES["usage"] == 2
