"""MotorBus against hand-made motor frames on python-can's virtual interface (no mock robot)."""

from __future__ import annotations

import itertools
import time

import can
import numpy as np
import pytest

from hiwalk.hal.bus import (
    COMMAND_QUERY,
    JointCommand,
    MotorBus,
    expand_channels,
    open_can_channel,
    parse_channels,
    socketcan_missing,
)
from hiwalk.hal.errors import HalError
from hiwalk.hal.imu import CanImu
from hiwalk.hal.imu_frames import ImuSample, encode_imu_frame
from hiwalk.hal.protocol import (
    DataType,
    FrameKind,
    Mode,
    MotorState,
    Query,
    decode_command,
    decode_mit_many,
    encode_reply,
    firmware_table,
    frame_kind,
)
from hiwalk.robot import load_robot

ROBOT = load_robot()
N = len(ROBOT.joints)
TABLE = firmware_table(ROBOT.can.firmware)
INDEX = {name: i for i, name in enumerate(ROBOT.joint_names)}
_runs = itertools.count()


class Motors:
    """The motor side of every port: reads what the bus sent, answers with chosen states."""

    def __init__(self, channels: dict[str, str], rx_queue_size: int = 0) -> None:
        # Timestamps preserved: a frame carries the time `send` gives it (wall time unless a test says).
        self.buses = {port: can.Bus(interface="virtual", channel=channel, rx_queue_size=rx_queue_size,
                                    preserve_timestamps=True) for port, channel in channels.items()}

    def frames(self) -> dict[str, list[can.Message]]:
        result: dict[str, list[can.Message]] = {}
        for port, bus in self.buses.items():
            result[port] = []
            while (message := bus.recv(0)) is not None:
                result[port].append(message)
        return result

    def reply(self, joint: str, position: float, velocity: float = 0.0, torque: float = 0.0,
              query: Query = Query.STATE_TEMP, **fields) -> None:
        motor = ROBOT.joints[INDEX[joint]].motor
        state = MotorState(motor.id, Mode.MIT, fields.pop("fault", 0), position, velocity, torque,
                           fields.pop("temperature", 40.0))
        arbitration_id, data = encode_reply(state, table=TABLE, query=query)
        self.send(motor.port, arbitration_id, data, **fields)

    def send(self, port: str, arbitration_id: int, data: bytes, **flags) -> None:
        flags = {"is_extended_id": True, "is_fd": True, "timestamp": time.time(), **flags}
        self.buses[port].send(can.Message(arbitration_id=arbitration_id, data=data, **flags))

    def close(self) -> None:
        for bus in self.buses.values():
            bus.shutdown()


@pytest.fixture
def channels() -> dict[str, str]:
    run = next(_runs)
    return {port: f"bus-test-{run}-{port}" for port in ROBOT.can.ports}


@pytest.fixture
def rig(channels):
    motors = Motors(channels)
    imu = CanImu()
    # Wall-clock stamps on a machine others load: a generous reply window (the window has its own tests).
    bus = MotorBus(ROBOT, interface="virtual", channels=channels, imu=imu, reply_window_s=1.0)
    bus.open()
    yield bus, motors
    bus.close()
    motors.close()


def _command(rng: np.random.Generator) -> JointCommand:
    return JointCommand(Mode.MIT, rng.uniform(-0.5, 0.5, N), rng.uniform(-2, 2, N), rng.uniform(-3, 3, N),
                        ROBOT.array("kp"), ROBOT.array("kd"))


def test_send_writes_one_mit_frame_per_motor_in_motor_space(rig):
    bus, motors = rig
    command = _command(np.random.default_rng(1))
    bus.send(command)
    t = bus.transmission
    expected_position = t.joint_to_motor_position(command.position)
    expected_torque = t.joint_to_motor_torque(command.torque)
    expected_kp, _ = t.joint_to_motor_gains(command.kp, command.kd)
    frames = motors.frames()
    assert sum(len(f) for f in frames.values()) == N == bus.stats.sent
    for port, messages in frames.items():
        for message in messages:
            assert message.is_fd and message.is_extended_id
            motor_id, decoded, query = decode_command(message.arbitration_id, message.data, table=TABLE)
            i = next(i for i, j in enumerate(ROBOT.joints) if (j.motor.port, j.motor.id) == (port, motor_id))
            assert decoded.mode is Mode.MIT and query is COMMAND_QUERY
            assert decoded.position == pytest.approx(expected_position[i], abs=1e-3)
            assert decoded.torque == pytest.approx(expected_torque[i], abs=0.01)
            assert decoded.kp == pytest.approx(expected_kp[i], abs=0.02)
    # The ankle motors carry pitch +/- roll, not pitch and roll.
    a, b = INDEX["l_ankle_pitch"], INDEX["l_ankle_roll"]
    signs = np.array([j.motor.direction for j in ROBOT.joints])
    pitch, roll = command.position[a], command.position[b]
    assert expected_position[a] * signs[a] == pytest.approx(pitch + roll)
    assert expected_position[b] * signs[b] == pytest.approx(pitch - roll)


def test_one_to_many_packs_six_motors_a_frame(channels):
    motors = Motors(channels)
    bus = MotorBus(ROBOT, interface="virtual", channels=channels, one_to_many=True)
    with bus:
        command = _command(np.random.default_rng(2))
        bus.send(command)
        frames = motors.frames()
        bus.send(JointCommand.idle(Mode.BRAKE, N))
        idle = motors.frames()
    motors.close()
    per_port = {port: sum(j.motor.port == port for j in ROBOT.joints) for port in ROBOT.can.ports}
    for port, messages in frames.items():
        assert len(messages) == -(-per_port[port] // 6)
        decoded = {}
        for message in messages:
            commands, _ = decode_mit_many(message.arbitration_id, message.data, table=TABLE)
            decoded.update(commands)
        assert len(decoded) == per_port[port]
    assert all(len(messages) == 1 for messages in idle.values())
    assert all(frame_kind(m.arbitration_id, m.data) is FrameKind.ENABLE_MANY for m in idle["can0"])


def test_replies_become_joint_state_through_the_transmission(rig):
    bus, motors = rig
    bus.request_state()
    t = bus.transmission
    limits = np.array([j.position_limits for j in ROBOT.joints])
    joint_target = limits[:, 0] + np.linspace(0.1, 0.9, N) * (limits[:, 1] - limits[:, 0])
    motor = t.joint_to_motor_position(joint_target)
    for i, joint in enumerate(ROBOT.joints):
        motors.reply(joint.name, float(motor[i]), temperature=35.0 + i)
    state = bus.receive(timeout_s=0.5)
    np.testing.assert_allclose(state.position, joint_target, atol=2 * np.pi * 1e-4)
    np.testing.assert_allclose(state.temperature, 35.0 + np.arange(N), atol=0.05)
    assert (state.age_s < 0.5).all()
    assert bus.stats.received == N and bus.stats.lost == 0 and bus.stats.late == 0


def test_an_ankle_is_unknown_until_both_of_its_motors_answered(rig):
    bus, motors = rig
    bus.request_state()
    motors.reply("l_ankle_pitch", 0.2)
    motors.reply("l_knee", -0.3)
    state = bus.receive(0)
    assert np.isnan(state.position[[INDEX["l_ankle_pitch"], INDEX["l_ankle_roll"]]]).all()
    knee_sign = ROBOT.joints[INDEX["l_knee"]].motor.direction
    assert state.position[INDEX["l_knee"]] == pytest.approx(-0.3 * knee_sign, abs=1e-3)
    assert np.isinf(state.age_s[INDEX["l_ankle_roll"]])


def test_receive_zero_never_waits_and_receive_waits_for_its_deadline(channels):
    now, waits = [0.0], []

    def wait(remaining_s: float) -> None:
        waits.append(remaining_s)
        now[0] += 0.01

    motors = Motors(channels)
    bus = MotorBus(ROBOT, interface="virtual", channels=channels, clock=lambda: now[0], wait=wait)
    with bus:
        bus.send(JointCommand.idle(Mode.STOP, N))
        state = bus.receive(0)
        assert waits == []
        assert np.isnan(state.position).all() and np.isinf(state.age_s).all()
        bus.receive(0.03)
        assert now[0] >= 0.03 and waits == pytest.approx([0.03, 0.02, 0.01])
    motors.close()


def test_without_a_wait_hook_receive_waits_its_deadline_in_wall_time(rig):
    bus, _ = rig
    bus.send(JointCommand.idle(Mode.STOP, N))
    start = time.monotonic()
    bus.receive(0.03)
    assert time.monotonic() - start >= 0.03


def test_late_and_lost_replies_are_counted(rig):
    bus, motors = rig
    bus.request_state()
    motors.reply("l_knee", 0.1)
    bus.receive(0)  # gives up on the other 22
    bus.send(JointCommand.idle(Mode.STOP, N))
    motors.reply("r_knee", 0.1)  # a state reply after the next request: late
    state = bus.receive(0)
    assert np.isinf(state.age_s[INDEX["r_knee"]]) and np.isnan(state.position[INDEX["r_knee"]])
    bus.request_state()
    assert bus.stats.late == 1
    assert bus.stats.lost == (N - 1) + N
    assert bus.stats.received == 2


def test_repeat_command_sends_the_last_command_asking_for_the_state(rig):
    bus, motors = rig
    bus.repeat_command()  # nothing sent yet: a plain state request, which commands nothing
    assert all(frame_kind(m.arbitration_id, bytes(m.data)) is FrameKind.SYSTEM_COMMAND
               for messages in motors.frames().values() for m in messages)
    command = _command(np.random.default_rng(2))
    bus.send(command)
    sent = motors.frames()
    bus.repeat_command()
    repeated = motors.frames()
    for port in sent:
        for first, again in zip(sent[port], repeated[port], strict=True):
            _, mit, query = decode_command(first.arbitration_id, first.data, table=TABLE)
            _, mit_again, query_again = decode_command(again.arbitration_id, again.data, table=TABLE)
            assert mit_again == mit and (query, query_again) == (COMMAND_QUERY, Query.STATE_TEMP)


def test_a_reply_ages_from_the_request_it_answers(channels):
    now = [10.0]
    motors = Motors(channels)
    bus = MotorBus(ROBOT, interface="virtual", channels=channels, clock=lambda: now[0], stamp=lambda t: t)
    with bus:
        bus.request_state()
        now[0] += 0.003
        motors.reply("l_knee", -0.1, timestamp=now[0])
        now[0] += 0.010
        state = bus.receive(0)
    motors.close()
    assert state.age_s[INDEX["l_knee"]] == pytest.approx(0.013)  # not the 10 ms since it was read


def test_a_reply_after_its_window_is_late_and_not_used(channels):
    now = [10.0]
    motors = Motors(channels)
    bus = MotorBus(ROBOT, interface="virtual", channels=channels, clock=lambda: now[0], stamp=lambda t: t)
    with bus:
        bus.request_state()
        now[0] += 0.015  # 15 ms on the wire: past the 4 ms window
        motors.reply("l_knee", -0.1, timestamp=now[0])
        state = bus.receive(0)
    motors.close()
    assert bus.stats.late == 1
    assert np.isnan(state.position[INDEX["l_knee"]]) and np.isinf(state.age_s[INDEX["l_knee"]])


def test_a_replayed_reply_is_not_taken_as_fresh(rig):
    bus, motors = rig
    bus.request_state()
    motors.reply("l_knee", -0.1)
    bus.receive(0)
    bus.request_state()
    motors.reply("l_knee", -0.2)
    motors.reply("l_knee", -0.1)  # the first reply again, in the same window
    state = bus.receive(0)
    assert bus.stats.duplicates == 1
    assert state.position[INDEX["l_knee"]] == pytest.approx(0.2, abs=1e-3)


@pytest.mark.parametrize(("reading", "value"), [("position", -10.0), ("velocity", 51.0),
                                                ("temperature", 500.0)])
def test_an_implausible_reading_is_not_state_and_the_last_good_one_is_held(rig, reading, value):
    bus, motors = rig
    knee = INDEX["l_knee"]
    bus.request_state()
    motors.reply("l_knee", -0.3, velocity=1.0, temperature=40.0)
    good = bus.receive(0)
    bus.request_state()
    fields = {"position": -0.3, "velocity": 1.0, "temperature": 40.0, reading: value}
    motors.reply("l_knee", fields.pop("position"), **fields)
    state = bus.receive(0)
    assert bus.stats.implausible == 1 and state.bad_readings[knee] == 1
    for name in ("position", "velocity", "temperature"):
        assert getattr(state, name)[knee] == pytest.approx(getattr(good, name)[knee])
    assert state.age_s[knee] >= good.age_s[knee]  # its age runs on from the good one
    bus.request_state()
    motors.reply("l_knee", -0.3, velocity=1.0, temperature=40.0)
    assert bus.receive(0).bad_readings[knee] == 0


def _reply_frame(joint: str, query: Query = Query.STATE_TEMP, dtype: DataType = DataType.INT16
                 ) -> tuple[str, int, bytes]:
    motor = ROBOT.joints[INDEX[joint]].motor
    state = MotorState(motor.id, Mode.MIT, 0, -0.1, 0.0, 0.0, 40.0, count=1)
    return (motor.port, *encode_reply(state, table=TABLE, query=query, dtype=dtype))


@pytest.mark.parametrize("frame", [
    pytest.param(lambda: (*_reply_frame("l_knee"), {"is_extended_id": False}), id="11-bit"),
    pytest.param(lambda: (*_reply_frame("l_knee"), {"is_fd": False}), id="classic CAN"),
    pytest.param(lambda: (*_reply_frame("l_knee", dtype=DataType.INT32), {}), id="int32 layout"),
    pytest.param(lambda: (*_reply_frame("l_knee", dtype=DataType.FLOAT32), {}), id="float32 layout"),
    pytest.param(lambda: (*_reply_frame("l_knee", Query.MODE_FAULT_COUNT), {}), id="a query not asked"),
    pytest.param(lambda: ("can1", *encode_imu_frame(ImuSample((1, 0, 0, 0), (0, 0, 0), (0, 0, 9.81), 1, 1)),
                          {}), id="IMU on a wrong port"),
])
def test_frames_the_bus_did_not_ask_for_are_rejected_and_counted(rig, frame):
    bus, motors = rig
    port, arbitration_id, data, flags = frame()
    bus.request_state()
    if flags.get("is_extended_id") is False:
        arbitration_id &= 0x7FF
    motors.send(port, arbitration_id, data, **{"is_fd": True, **flags})
    state = bus.receive(0)
    assert bus.stats.rejected == 1
    assert np.isnan(state.position).all() and bus.imu.latest() is None


def test_error_frames_bus_off_garbage_and_strangers_are_counted(rig):
    bus, motors = rig
    motors.send("can1", 0x40, bytes(8), is_error_frame=True)
    motors.send("can1", 0x04, bytes(8), is_error_frame=True)
    motors.send("can0", 0x1FFFFFFF, b"\x01\x02")
    stranger = MotorState(99, Mode.MIT, 0, 0.0, 0.0, 0.0, 30.0)
    motors.send("can2", *encode_reply(stranger, table=TABLE, query=Query.STATE_TEMP))
    bus.receive(0)
    assert bus.stats.error_frames == 2 and bus.stats.bus_off == 1
    assert bus.stats.decode_errors == 1 and bus.stats.rejected == 1


def test_imu_frames_reach_the_can_imu(rig):
    bus, motors = rig
    for sequence in (7, 8, 11):
        sample = ImuSample((1, 0, 0, 0), (0.1, 0.2, 0.3), (0, 0, 9.81), sequence, 1000 * sequence)
        motors.send("can0", *encode_imu_frame(sample))
    bus.receive(0)
    latest = bus.imu.latest()
    assert latest.sequence == 11 and latest.gyro == pytest.approx((0.1, 0.2, 0.3))
    assert bus.imu.missed == 2
    assert bus.imu.age_s() < 1.0


def test_a_repeated_imu_frame_is_not_a_new_sample_and_never_underflows_missed():
    now = [0.0]
    imu = CanImu(clock=lambda: now[0])
    first = encode_imu_frame(ImuSample((1, 0, 0, 0), (0.1, 0, 0), (0, 0, 9.81), 7, 7000))[1]
    imu.feed(first)
    now[0] = 0.05
    imu.feed(first)  # duplicated, or an IMU frozen on its last frame
    imu.feed(encode_imu_frame(ImuSample((1, 0, 0, 0), (0.1, 0, 0), (0, 0, 9.81), 6, 6000))[1])  # older
    assert imu.missed == 0 and imu.repeated == 2 and imu.samples == 1
    assert imu.age_s() == pytest.approx(0.05)  # still the first sample's age: a frozen IMU goes stale
    imu.feed(encode_imu_frame(ImuSample((1, 0, 0, 0), (0.1, 0, 0), (0, 0, 9.81), 9, 9000))[1])
    assert imu.missed == 1 and imu.age_s() == 0.0


def test_a_full_receiver_never_blocks_send(channels):
    motors = Motors(channels, rx_queue_size=3)
    bus = MotorBus(ROBOT, interface="virtual", channels=channels)
    with bus:
        bus.send(JointCommand.idle(Mode.BRAKE, N))  # returns, counting what the full queues refused
    motors.close()
    assert bus.stats.send_errors == N - 3 * len(ROBOT.can.ports)
    assert bus.stats.sent == 3 * len(ROBOT.can.ports)


def test_bad_commands_are_refused_before_anything_is_sent(rig):
    bus, motors = rig
    command = _command(np.random.default_rng(3))
    command.position[5] = np.nan
    with pytest.raises(ValueError, match=r"JointCommand\.position"):
        bus.send(command)
    with pytest.raises(ValueError, match="MIT, BRAKE or STOP"):
        bus.send(JointCommand.idle(Mode.POS, N))
    too_fast = _command(np.random.default_rng(3))
    too_fast.velocity[0] = 1e4
    with pytest.raises(ValueError, match="does not encode"):
        bus.send(too_fast)
    assert sum(len(f) for f in motors.frames().values()) == 0


def test_probe_names_every_silent_motor(rig):
    bus, _ = rig
    first = ROBOT.joints[0]
    expected = rf"from {N} of {N} motors: {first.name} \({first.motor.port} id {first.motor.id}\)"
    with pytest.raises(HalError, match=expected):
        bus.probe(timeout_s=0.01)


def test_set_command_timeout_goes_to_every_motor(rig):
    bus, motors = rig
    bus.set_command_timeout(250)
    assert sum(len(f) for f in motors.frames().values()) == N
    with pytest.raises(ValueError, match="command timeout 0 ms"):
        bus.set_command_timeout(0)


@pytest.mark.skipif(socketcan_missing("probe") is None, reason="this machine has SocketCAN")
def test_socketcan_missing_is_one_clear_sentence():
    bus = MotorBus(ROBOT, interface="socketcan", channels={port: "vcan0" for port in ROBOT.can.ports})
    with pytest.raises(HalError) as error:
        bus.open()
    message = str(error.value)
    assert message.startswith("CAN channel vcan0: this machine has no SocketCAN support")
    assert "hiwalk-deploy --mock" in message and "\n" not in message


def test_unknown_interface_and_missing_port_are_named():
    with pytest.raises(HalError, match="CAN interface 'pcan'"):
        open_can_channel("pcan", "x", fd=True)
    with pytest.raises(HalError, match="no channel for port can3"):
        MotorBus(ROBOT, interface="virtual", channels={"can0": "a", "can1": "b", "can2": "c"})
    with pytest.raises(HalError, match="not open"):
        MotorBus(ROBOT, interface="virtual").send(JointCommand.idle(Mode.STOP, N))


@pytest.mark.parametrize("channel", ["vcan0", "80", "70000"])
def test_a_udp_channel_must_be_a_port_number(channel):
    with pytest.raises(HalError, match=f"CAN channel '{channel}': a udp_multicast channel is a UDP port number"):
        open_can_channel("udp_multicast", channel, fd=True)


def test_one_numbered_name_stands_for_consecutive_channels():
    ports = ROBOT.can.ports
    assert expand_channels(ROBOT, "vcan8") == {p: f"vcan{8 + i}" for i, p in enumerate(ports)}
    assert expand_channels(ROBOT, "43113") == {p: str(43113 + i) for i, p in enumerate(ports)}
    listed = ",".join(f"v{p}" for p in ports)
    assert expand_channels(ROBOT, listed) == parse_channels(ROBOT, listed)


def test_parse_channels_accepts_lists_and_pairs():
    ports = ROBOT.can.ports
    assert parse_channels(ROBOT, ",".join(f"v{p}" for p in ports)) == {p: f"v{p}" for p in ports}
    pairs = ",".join(f"{p}=x{p}" for p in reversed(ports))
    assert parse_channels(ROBOT, pairs) == {p: f"x{p}" for p in ports}
    with pytest.raises(HalError, match=f"expected {len(ports)} channels"):
        parse_channels(ROBOT, "vcan0")
    with pytest.raises(HalError, match="unknown port 'can9'"):
        parse_channels(ROBOT, "can9=vcan0")
    with pytest.raises(HalError, match=f"no channel for port {ports[1]}"):
        parse_channels(ROBOT, f"{ports[0]}=vcan0")
