"""The firmware's other frames, sent raw: periodic replies, set zero, change id, reboot, CAN-MIT, broadcast,
other modes, garbage."""

from __future__ import annotations

from collections.abc import Iterator

import can
import pytest

from hiwalk.hal.protocol import (
    BROADCAST_ID,
    ChangeId,
    DataType,
    FrameKind,
    Mode,
    MotorCommand,
    PeriodicReply,
    Query,
    Reboot,
    SetZero,
    StateRequest,
    decode_reply,
    encode_classic_mit,
    encode_command,
    encode_system_command,
    firmware_table,
    frame_kind,
)
from hiwalk.mock import MockRobot
from hiwalk.robot import load_robot

ROBOT = load_robot()
TABLE = firmware_table(ROBOT.can.firmware)
KNEE = next(j for j in ROBOT.joints if j.name == "l_knee")
KNEE_INDEX = ROBOT.joint_names.index("l_knee")


class Host:
    """A bare python-can host on the knee's port."""

    def __init__(self, mock: MockRobot, channel: str) -> None:
        self.mock = mock
        self.bus = can.Bus(interface="virtual", channel=channel)

    def send(self, frame: tuple[int, bytes]) -> None:
        self.bus.send(can.Message(arbitration_id=frame[0], data=frame[1], is_extended_id=True, is_fd=True))

    def replies(self, seconds: float | None = None) -> list:
        self.mock.advance(seconds if seconds is not None else self.mock.physics_dt)
        states = []
        while (message := self.bus.recv(0)) is not None:
            if frame_kind(message.arbitration_id, message.data) is FrameKind.STATE_REPLY:
                states.append(decode_reply(message.arbitration_id, message.data, table=TABLE))
        return states


@pytest.fixture
def host(channels) -> Iterator[Host]:
    mock = MockRobot(ROBOT, channels=channels, initial="hanging", imu_rate_hz=1.0)
    with mock:
        host = Host(mock, channels[KNEE.motor.port])
        yield host
        host.bus.shutdown()


def _system(command, motor_id: int = KNEE.motor.id) -> tuple[int, bytes]:
    return encode_system_command(motor_id, command, table=TABLE)


def test_periodic_replies_come_at_their_period_unasked(host):
    host.send(_system(PeriodicReply(Query.STATE, 10_000)))
    states = host.replies(0.1)
    assert len(states) == pytest.approx(10, abs=1)
    assert {s.motor_id for s in states} == {KNEE.motor.id}
    host.send(_system(PeriodicReply(Query.STATE, 0)))
    host.replies()
    assert host.replies(0.05) == []


def test_set_zero_makes_the_present_position_read_zero(host):
    host.send(_system(StateRequest(Query.STATE)))
    (before,) = host.replies()
    host.send(_system(SetZero()))
    host.send(_system(StateRequest(Query.STATE)))
    (after,) = host.replies()
    assert abs(before.position) > 0.1  # the default pose bends the knee
    assert after.position == pytest.approx(0.0, abs=1e-3)


def test_change_id_moves_the_motor_to_its_new_id(host):
    host.send(_system(ChangeId(42)))
    host.replies()
    host.send(_system(StateRequest(Query.STATE), motor_id=42))
    host.send(_system(StateRequest(Query.STATE)))
    assert [s.motor_id for s in host.replies()] == [42]


def test_broadcast_reaches_every_motor_of_the_port_and_reboot_stops_them(host):
    mit = MotorCommand(Mode.MIT, position=0.0, kp=5.0, kd=0.1)
    host.send(encode_command(BROADCAST_ID, mit, table=TABLE, query=Query.STATE))
    states = host.replies()
    on_port = sum(j.motor.port == KNEE.motor.port for j in ROBOT.joints)
    assert len(states) == on_port and all(s.mode is Mode.MIT for s in states)
    host.send(_system(Reboot(), motor_id=BROADCAST_ID))
    host.send(_system(StateRequest(Query.STATE), motor_id=BROADCAST_ID))
    assert all(s.mode is Mode.STOP for s in host.replies())


def test_a_can_mit_frame_drives_the_motor_and_gets_a_classic_reply(host):
    host.send(encode_classic_mit(KNEE.motor.id, 0.0, 0.0, 1.5, 0.0, 0.0, table=TABLE))
    (state,) = host.replies()
    assert state.query is Query.CLASSIC_STATE and state.mode is None
    assert host.mock.firmware.torque[KNEE_INDEX] == pytest.approx(1.5, abs=0.05)


def test_other_modes_are_refused_and_garbage_is_counted(host):
    host.send(encode_command(KNEE.motor.id, MotorCommand(Mode.VEL, velocity=1.0), table=TABLE,
                             dtype=DataType.INT32))
    (state,) = host.replies()
    assert state.mode is Mode.STOP
    assert host.mock.stats.refused == 1
    host.send((0x1FFFFFFF, b"\x01"))
    host.replies()
    assert host.mock.stats.bad_frames == 1
