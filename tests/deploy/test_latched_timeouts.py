"""A command timeout the last session left latched in the motors (the mock latches it as moteus' watchdog does,
docs/hal.md): refused with the remedy named, cleared only on the operator's --clear-timeouts."""

from __future__ import annotations

import pytest

from hiwalk.deploy.session import Session, SessionError
from hiwalk.deploy.state_machine import State
from hiwalk.deploy.telemetry import read_events
from hiwalk.hal.protocol import Fault
from hiwalk.mock import MockFaults
from hiwalk.shipped import DEFAULT_POLICY

from .conftest import ROBOT, quick_options


def latch_timeouts(session: Session) -> None:
    """What the end of a session leaves: a command (the brake), then silence past the command timeout."""
    session.loop.bus.send(session.safety.brake())
    mock = session.mock
    for _ in range(round(2 * ROBOT.can.command_timeout_ms / 1000 / mock.physics_dt)):
        mock.advance(mock.physics_dt)
    assert (mock.firmware.timed_out).all()


def test_a_latched_timeout_is_refused_naming_the_remedy(tmp_path):
    session = Session(quick_options(DEFAULT_POLICY, tmp_path))
    try:
        session.open()
        latch_timeouts(session)
        with pytest.raises(SessionError, match=r"latched in .*run again with --clear-timeouts") as refused:
            session.connect()
        assert refused.value.code == "hardware"
        assert session.mock.firmware.timed_out.all()  # nothing was sent to clear it
    finally:
        session.close("hardware", "refused")


def test_clear_timeouts_acknowledges_them_and_the_session_runs(tmp_path):
    session = Session(quick_options(DEFAULT_POLICY, tmp_path, clear_timeouts=True, mock_initial="hanging"))
    try:
        session.open()
        latch_timeouts(session)
        session.connect()
        assert not session.mock.firmware.timed_out.any()
        assert all(info.fault == Fault.NONE for info in session.infos.values())
        loop = session.loop
        while loop.machine.state is not State.STAND:
            assert loop.step(), loop.machine.history[-1].cause
        [event] = [e for e in read_events(session.folder) if e["kind"] == "timeouts_cleared"]
        assert sorted(event["joints"]) == sorted(ROBOT.joint_names)
    finally:
        session.close("finished", None)


def test_clear_timeouts_does_not_clear_another_fault(tmp_path):
    faults = MockFaults(fault_codes={"l_knee": int(Fault.UNDER_VOLTAGE)})
    session = Session(quick_options(DEFAULT_POLICY, tmp_path, clear_timeouts=True, mock_faults=faults))
    try:
        session.open()
        latch_timeouts(session)
        with pytest.raises(SessionError, match=r"l_knee: bus under-voltage.*power-cycle or reboot"):
            session.connect()
    finally:
        session.close("hardware", "refused")
