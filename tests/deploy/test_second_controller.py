"""One controller per bus: a controller already on the bus refuses the start in one line naming the bus and the
ids heard; one that starts sending mid-session trips the session within two cycles (lockstep, virtual bus)."""

from __future__ import annotations

from dataclasses import replace

import can
import pytest

from hiwalk.deploy.cycle_record import TRIP_CAUSES
from hiwalk.deploy.safety import TripCause
from hiwalk.deploy.session import Session, SessionError
from hiwalk.deploy.state_machine import EndReason, State
from hiwalk.hal.protocol import Mode, MotorCommand, encode_command, firmware_table
from hiwalk.shipped import DEFAULT_POLICY

from .conftest import ROBOT, quick_options

TABLE = firmware_table(ROBOT.can.firmware)


def foreign_mit(motor_id: int) -> can.Message:
    """A MIT command another host sends, as the motors' firmware reads it."""
    arbitration_id, data = encode_command(motor_id, MotorCommand(Mode.MIT, position=0.3, kp=40.0, kd=1.0),
                                          table=TABLE)
    return can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=True, is_fd=True,
                       bitrate_switch=True)


def test_a_second_session_on_the_bus_is_refused_before_it_sends_anything(tmp_path):
    first = Session(quick_options(DEFAULT_POLICY, tmp_path / "a", stand_time=None))
    channels = first.options.can
    second = Session(replace(quick_options(DEFAULT_POLICY, tmp_path / "b"), can=channels, mock=False, lockstep=False,
                             interface="virtual", imu="can"))
    try:
        first.open()
        first.connect()
        second.open()  # its sockets hear the first session's frames from here on
        for _ in range(5):
            assert first.loop.step()
        sent_before = second.bus.stats.sent
        with pytest.raises(SessionError) as refused:
            second.connect()
        message = str(refused.value)
        assert refused.value.code == "hardware" and "\n" not in message
        assert "another controller is sending motor commands on this bus" in message
        port, channel = ROBOT.can.ports[0], channels.split(",")[0]
        ids = sorted(j.motor.id for j in ROBOT.joints if j.motor.port == port)
        assert f"{port} ({channel}): ids {', '.join(map(str, ids))}" in message
        assert second.bus.stats.sent == sent_before == 0  # refused while listening: nothing claimed the bus
        for _ in range(5):  # the first session never heard the second
            assert first.loop.step()
        assert first.loop.machine.state is not State.DAMP
    finally:
        second.close("hardware", "refused")
        first.close("finished", None)


@pytest.mark.parametrize("state", [State.PASSIVE, State.STAND, State.WALK], ids=lambda s: s.value)
def test_a_foreign_command_mid_session_trips_within_two_cycles(tmp_path, state):
    passive_s = 0.1 if state is State.PASSIVE else 0.02  # longer, a standing robot sags at zero torque
    session = Session(quick_options(DEFAULT_POLICY, tmp_path, command="0.3,0,0", passive_time=passive_s))
    intruder = None
    try:
        session.open()
        session.connect()
        loop = session.loop
        while loop.machine.state is not state:
            assert loop.step()
        port = ROBOT.can.ports[1]
        intruder = can.Bus(interface="virtual", channel=session.channels[port], receive_own_messages=False)
        motor = next(j.motor.id for j in ROBOT.joints if j.motor.port == port)
        intruder.send(foreign_mit(motor))
        sent_at = loop.cycle_index
        while loop.machine.state is not State.DAMP:
            assert loop.step()
        assert loop.cycle_index - sent_at <= 2
        assert loop.machine.end_reason is EndReason.SAFETY
        assert loop.machine.history[-1].cause.startswith("safety: another controller's command frames")
        assert f"{port} ({session.channels[port]}): ids {motor}" in loop.machine.history[-1].cause
        assert TRIP_CAUSES.index(TripCause.FOREIGN_CONTROLLER) == len(TRIP_CAUSES) - 1  # older runs' indices hold
    finally:
        if intruder is not None:
            intruder.shutdown()
        session.close("safety", "tripped")


def test_a_foreign_sender_already_there_refuses_the_start(tmp_path):
    session = Session(quick_options(DEFAULT_POLICY, tmp_path))
    intruder = None
    try:
        session.open()
        port = ROBOT.can.ports[2]
        intruder = can.Bus(interface="virtual", channel=session.channels[port], receive_own_messages=False)
        intruder.send(foreign_mit(3))
        with pytest.raises(SessionError, match=rf"{port} \({session.channels[port]}\): ids 3\)"):
            session.connect()
    finally:
        if intruder is not None:
            intruder.shutdown()
        session.close("hardware", "refused")
