"""What a bad wire does to a session, in lockstep on the mock: loss and delay, a glitched reading, a stall.
The 60 s floors in real time live in benchmarks/fault_campaign.py."""

from __future__ import annotations

import numpy as np

from hiwalk.deploy.loop import LoopConfig
from hiwalk.deploy.safety import TripCause
from hiwalk.deploy.session import Session
from hiwalk.deploy.state_machine import EndReason, State
from hiwalk.deploy.telemetry import read_cycles
from hiwalk.shipped import DEFAULT_POLICY

from .conftest import ROBOT, pelvis_height, quick_options, step_until, trips

PERIOD = 1.0 / ROBOT.policy_rate_hz
TIMEOUT_S = ROBOT.can.command_timeout_ms / 1000
KNEE = ROBOT.joint_names.index("l_knee")


def test_five_percent_loss_both_ways_keeps_walking(tmp_path) -> None:
    walk_s = 4.0  # the old 30 ms stale rule ended 2 of 3 such sessions within 3 s
    options = quick_options(DEFAULT_POLICY, tmp_path / "runs", command="0.4,0,0",
                            loop=LoopConfig(ramp_min_s=0.6, duration_s=0.02 + 0.6 + 0.3 + walk_s))
    session = Session(options)
    try:
        session.open()
        session.connect()
        session.mock.faults.drop_rate = session.mock.faults.command_drop_rate = 0.05
        loop = session.loop
        lowest = np.inf
        while loop.step():
            if loop.machine.state is State.WALK:
                lowest = min(lowest, pelvis_height(session))
        assert loop.machine.end_reason is EndReason.FINISHED, trips(session)
        assert lowest > 0.38
        assert session.bus.stats.lost > 100 and session.mock.stats.commands_dropped > 100
    finally:
        session.close("finished", None)


def test_replies_delayed_15_ms_are_late_never_state_and_trip_before_the_motors_timeout(open_session) -> None:
    with open_session() as session:
        step_until(session, State.STAND)
        loop = session.loop
        session.mock.faults.reply_delay_s = 0.015
        onset, received, late = session.clock.now(), session.bus.stats.received, session.bus.stats.late
        held = loop.bus.receive(0).position.copy()
        step_until(session, State.DAMP, limit_s=1.0)
        tripped_after = session.clock.now() - onset
        assert trips(session)[0]["cause"] == TripCause.STALE_MOTOR.value
        assert tripped_after < TIMEOUT_S
        # no firmware timed out: every motor was still under command when DAMP went out
        assert not session.mock.firmware.timed_out.any()
        stats = session.bus.stats
        assert stats.late - late == stats.received - received > 2 * len(ROBOT.joints)  # every one late
        np.testing.assert_array_equal(loop.bus.receive(0).position, held)  # no late reply became state
    rows = read_cycles(session.folder)  # the cycle rows show the count
    assert rows["late"][0] == 0 and rows["late"][-1] == stats.late


def test_one_glitched_reading_is_not_used_and_many_trip(open_session) -> None:
    with open_session() as session:
        step_until(session, State.STAND)
        loop = session.loop
        before = loop.bus.receive(0).position[KNEE]
        session.mock.faults.glitch = {"l_knee": (-10.0, 0.0)}
        assert loop.step()  # the glitched replies of one cycle
        session.mock.faults.glitch = {}
        for _ in range(3):
            assert loop.step()
        assert not trips(session) and loop.machine.state is State.STAND
        assert abs(loop.bus.receive(0).position[KNEE] - before) < 0.05
        assert session.bus.stats.implausible >= 1
        session.mock.faults.glitch = {"l_knee": (-10.0, 0.0)}
        step_until(session, State.DAMP, limit_s=0.5)
        assert trips(session)[0]["cause"] == TripCause.IMPLAUSIBLE.value


def test_a_stall_of_one_and_a_half_periods_is_no_trip(open_session) -> None:
    with open_session() as session:
        step_until(session, State.STAND)
        session.mock.advance(1.5 * PERIOD)  # the loop stalled: the motors hold their last target
        for _ in range(5):
            assert session.loop.step()
        assert not trips(session)


def test_a_stall_near_the_motors_timeout_trips_overrun(open_session) -> None:
    with open_session() as session:
        step_until(session, State.STAND)
        # With the period that follows, no command goes out for 90 ms: inside the motors' 100 ms timeout
        session.mock.advance(TIMEOUT_S - 1.5 * PERIOD)
        session.loop.step()
        assert session.loop.machine.state is State.DAMP
        assert not session.mock.firmware.timed_out.any()  # DAMP came first
        trip = trips(session)[0]
        assert trip["cause"] == TripCause.OVERRUN.value and "no command sent" in trip["detail"]
