"""ForeignCommands: a command frame this bus did not send is another controller's; replies and the IMU are not
commands; on UDP multicast (which loops frames back) our own echo is not foreign."""

from hiwalk.hal.bus_guard import ForeignCommands
from hiwalk.hal.imu_frames import IMU_FRAME_ID
from hiwalk.hal.protocol import Mode, MotorCommand, MotorState, encode_command, encode_reply, firmware_table
from hiwalk.robot import load_robot

TABLE = firmware_table(load_robot().can.firmware)
COMMAND = encode_command(3, MotorCommand(Mode.MIT, position=0.1, kp=10.0), table=TABLE)


def test_a_command_is_foreign_and_named_by_port_and_id():
    guard = ForeignCommands()
    assert guard.feed("can1", *COMMAND)
    assert guard.frames == 1 and guard.describe({"can1": "vcan1"}) == "can1 (vcan1): ids 3"


def test_replies_and_the_imu_are_not_commands():
    guard = ForeignCommands()
    reply_id, reply = encode_reply(MotorState(3, Mode.MIT, 0, 0.0, 0.0, 0.0), table=TABLE)
    assert not guard.feed("can0", reply_id, reply)
    assert not guard.feed("can0", IMU_FRAME_ID, bytes(8))
    assert guard.frames == 0


def test_on_udp_our_own_echo_is_not_foreign_but_another_frame_is():
    guard = ForeignCommands(echoes=True)
    guard.sent("can0", *COMMAND)
    assert guard.feed("can0", *COMMAND) and guard.frames == 0  # the echo: a command, ours
    assert guard.feed("can0", *COMMAND) and guard.frames == 1  # the same frame again: nobody of ours sent it
    other = encode_command(3, MotorCommand(Mode.MIT, position=0.2, kp=10.0), table=TABLE)
    guard.sent("can0", *COMMAND)
    assert guard.feed("can0", *other) and guard.frames == 2
