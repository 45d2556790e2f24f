"""The firmware's torque law per mode, and that it follows every change of command, timeout and fault at once;
what each motor's firmware says about itself, and the start-up probe's verdict on it."""

import itertools
from contextlib import contextmanager

import can
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hiwalk.hal.bus import MotorBus
from hiwalk.hal.bus_guard import LISTEN_BEFORE_CLAIM_S
from hiwalk.hal.errors import HalError
from hiwalk.hal.identify import Identification
from hiwalk.hal.protocol import (
    Acknowledgement,
    Mode,
    MotorCommand,
    Query,
    SetZero,
    Version,
    VersionLayout,
    decode_acknowledgement,
    encode_system_command,
    firmware_table,
)
from hiwalk.mock import MockRobot
from hiwalk.mock.firmware import BRAKE_DAMPING, FirmwareIdentity, MotorFirmware
from hiwalk.robot import load_robot

TIMEOUT_S = 0.1
LIMIT_NM = 10.0
POSITION = np.array([0.1, -0.2, 0.3, 0.05])
VELOCITY = np.array([1.0, -2.0, 0.5, -0.25])
MIT = MotorCommand(Mode.MIT, position=0.4, velocity=0.2, torque=0.5, kp=8.0, kd=0.6)


def mit_torque(i: int) -> float:
    return MIT.kp * (MIT.position - POSITION[i]) + MIT.kd * (MIT.velocity - VELOCITY[i]) + MIT.torque


@pytest.fixture
def firmware() -> MotorFirmware:
    return MotorFirmware(np.full(4, LIMIT_NM), np.full(4, 30.0), TIMEOUT_S)


def test_each_mode_applies_its_law(firmware):
    for i, command in enumerate((MIT, MotorCommand(Mode.BRAKE), MotorCommand(Mode.STOP))):
        assert firmware.command(i, command, now=0.0)
    torque = firmware.step(POSITION, VELOCITY, now=0.001)
    np.testing.assert_allclose(torque, [mit_torque(0), -BRAKE_DAMPING * VELOCITY[1], 0.0, 0.0])


def test_a_new_command_acts_from_the_next_step(firmware):
    firmware.command(0, MIT, now=0.0)
    assert firmware.step(POSITION, VELOCITY, now=0.001)[0] == pytest.approx(mit_torque(0))
    firmware.command(0, MotorCommand(Mode.BRAKE), now=0.002)
    assert firmware.step(POSITION, VELOCITY, now=0.002)[0] == pytest.approx(-BRAKE_DAMPING * VELOCITY[0])
    firmware.command(0, MotorCommand(Mode.STOP), now=0.003)
    assert firmware.step(POSITION, VELOCITY, now=0.003)[0] == 0.0


def test_the_torque_saturates_at_the_motor_limit(firmware):
    firmware.command(0, MotorCommand(Mode.MIT, position=5.0, kp=100.0), now=0.0)
    firmware.command(1, MotorCommand(Mode.MIT, position=-5.0, kp=100.0), now=0.0)
    torque = firmware.step(POSITION, VELOCITY, now=0.001)
    assert torque[:2].tolist() == [LIMIT_NM, -LIMIT_NM]


def test_a_silent_motor_brakes_just_after_its_timeout_and_the_others_keep_their_law(firmware):
    firmware.command(0, MIT, now=0.0)
    firmware.command(1, MIT, now=0.05)
    assert firmware.step(POSITION, VELOCITY, now=TIMEOUT_S)[0] == pytest.approx(mit_torque(0))
    torque = firmware.step(POSITION, VELOCITY, now=TIMEOUT_S + 0.001)
    assert torque[0] == pytest.approx(-BRAKE_DAMPING * VELOCITY[0])
    assert torque[1] == pytest.approx(mit_torque(1))
    assert firmware.timed_out.tolist() == [True, False, False, False]  # never commanded: never armed
    assert firmware.step(POSITION, VELOCITY, now=0.05 + TIMEOUT_S + 0.001)[1] == pytest.approx(
        -BRAKE_DAMPING * VELOCITY[1])


def test_a_later_command_moves_the_timeout_on(firmware):
    firmware.command(0, MIT, now=0.0)
    firmware.step(POSITION, VELOCITY, now=0.01)
    firmware.command(0, MIT, now=0.09)
    assert firmware.step(POSITION, VELOCITY, now=0.15)[0] == pytest.approx(mit_torque(0))
    assert not firmware.timed_out[0]


def test_an_injected_fault_disables_the_output_until_cleared(firmware):
    firmware.command(0, MIT, now=0.0)
    firmware.inject_faults(np.array([0x20, 0, 0, 0]))
    assert firmware.step(POSITION, VELOCITY, now=0.001)[0] == 0.0
    assert firmware.reported_mode(0) is Mode.FAULT
    firmware.inject_faults(np.zeros(4, dtype=int))
    assert firmware.step(POSITION, VELOCITY, now=0.002)[0] == pytest.approx(mit_torque(0))


# --- identification: the mock's FirmwareIdentity against MotorBus.probe -------------------------------------

ROBOT = load_robot()
KNEE = next(j for j in ROBOT.joints if j.name == "l_knee")
WHO = rf"l_knee \({KNEE.motor.port} id {KNEE.motor.id}\)"
_runs = itertools.count()


@contextmanager
def probing(**identities: FirmwareIdentity):
    """A hanging mock whose motors report `identities` (joint -> identity), and a lockstep bus on it."""
    channels = {port: f"identify-test-{next(_runs)}-{port}" for port in ROBOT.can.ports}
    mock = MockRobot(ROBOT, channels=channels, initial="hanging", identities=identities)
    bus = MotorBus(ROBOT, interface="virtual", channels=channels, clock=lambda: mock.sim_time,
                   wait=lambda _: mock.advance(mock.physics_dt), stamp=lambda t: t)
    with mock, bus:
        yield mock, bus


def knee(**changes) -> FirmwareIdentity:
    return FirmwareIdentity(**{"firmware": Version(0, 3, 3), "model": KNEE.motor.model.name, **changes})


@pytest.mark.parametrize("identity", [
    knee(),  # motor.c's current layouts: 04 patch minor major, ASCII model
    knee(firmware=Version(1, 2, 0), version_layout=VersionLayout.PACKED, model_nibbles=True),  # the older ones
], ids=["current layouts", "packed version, nibble model"])
def test_probe_identifies_every_layout_and_returns_once_all_have_answered(identity):
    with probing(l_knee=identity) as (mock, bus):
        start = mock.sim_time
        infos = bus.probe(timeout_s=0.5)
        elapsed = mock.sim_time - start
    assert infos["l_knee"].firmware == identity.firmware
    assert infos["l_knee"].model == KNEE.motor.model.name and infos["l_knee"].identified
    assert infos["l_knee"].hardware == identity.hardware
    assert elapsed < LISTEN_BEFORE_CLAIM_S + 0.01  # simulated: the listen, one round trip, not the 0.5 s timeout


@pytest.mark.parametrize(("identity", "refusal"), [
    (knee(model="4538"), rf"{WHO} reports motor model 4538, robot.yaml says {KNEE.motor.model.name}"),
    (knee(model="4538", model_nibbles=True), rf"{WHO} reports motor model 4538, robot.yaml says"),
    (knee(firmware=Version(0, 1, 8)), rf"{WHO} reports firmware 0.1.8; robot.yaml's hightorque-v0.3.3 needs 0.3.3"),
    (knee(firmware=None, model=None), rf"{WHO} answers state requests but reports no firmware version and no "
                                      r"motor model; .*--accept-unidentified-motors"),
    (knee(model=None), rf"{WHO} answers state requests but reports no motor model"),
    (knee(firmware=Version(3, 9, 1), older_protocol=True),
     rf"{WHO} answers only HighTorque's older protocol .*firmware 3.9.1; robot.yaml's hightorque-v0.3.3 needs"),
])
def test_probe_refuses_a_motor_that_is_not_what_robot_yaml_says(identity, refusal):
    with probing(l_knee=identity) as (mock, bus), pytest.raises(HalError, match=refusal) as error:
        bus.probe(timeout_s=0.05)
    assert "no motor was enabled" in str(error.value) and "\n" not in str(error.value)
    assert mock.firmware.mode == [Mode.STOP] * len(ROBOT.joints)  # nothing was commanded


def test_the_override_accepts_only_a_firmware_that_reports_nothing():
    with probing(l_knee=knee(firmware=None, model=None)) as (_, bus):
        infos = bus.probe(timeout_s=0.05, accept_unidentified=True)
    assert not infos["l_knee"].identified and infos["l_knee"].model is None
    assert all(info.identified for name, info in infos.items() if name != "l_knee")
    with probing(l_knee=knee(model="4538")) as (_, bus), pytest.raises(HalError, match="reports motor model 4538"):
        bus.probe(timeout_s=0.05, accept_unidentified=True)


def test_probe_names_a_motor_that_answers_in_an_unknown_layout():
    with probing() as (mock, bus):
        # The knee's firmware answers its state request with a query code v0.3.3 does not have.
        responder = mock.responder
        real_reply = responder._reply

        def odd_reply(i, query, reply_type, now):
            if ROBOT.joints[i].name == "l_knee":
                mock.wire.queue(responder.ports[i], 0x10000 | KNEE.motor.id << 8, bytes.fromhex("0F 1C 00 C8 00"),
                                now)
            else:
                real_reply(i, query, reply_type, now)

        responder._reply = odd_reply
        with pytest.raises(HalError, match=rf"{WHO} answers in a layout hiwalk does not know \(id 0x10400: 0f 1c"):
            bus.probe(timeout_s=0.05)



def test_the_mock_answers_a_currents_query_and_the_bus_keeps_position():
    with probing() as (mock, bus):
        bus.probe(timeout_s=0.05)
        before = bus.state().position.copy()
        bus.query = Query.CURRENTS
        bus.request_state()
        mock.advance(mock.physics_dt)
        state = bus.receive(0)
    assert mock.stats.encode_errors == 0 and bus.stats.decode_errors == 0
    assert bus.stats.received >= 2 * len(ROBOT.joints)
    np.testing.assert_array_equal(state.position, before)  # a CURRENTS reply carries no position: kept
    # ... and so is its age: that of the probe's state reply, one physics step before the currents request
    assert (state.age_s <= 2 * mock.physics_dt + 1e-9).all()


@settings(max_examples=400, deadline=None)
@given(arbitration_id=st.one_of(st.integers(0, 2**29 - 1), st.sampled_from([0x10400, 0x00400, 0x08400, 0x20400])),
       data=st.one_of(st.binary(max_size=64), st.builds(lambda head, rest: head + rest, st.sampled_from(
           [b"\x04", b"\x05", b"\x07", b"\x03", b"\x0b", b"\x00\xb5\x02", b"\x25\xb5\x02"]), st.binary(max_size=12))))
def test_identification_reads_any_frame_without_raising(arbitration_id, data):
    identification = Identification(ROBOT, firmware_table(ROBOT.can.firmware))
    identification.feed(KNEE.motor.port, arbitration_id, data)
    identification.refusals(accept_unidentified=False, timeout_s=0.1)


@pytest.mark.parametrize("acknowledges", [True, False])
def test_the_mock_acknowledges_system_commands_as_motor_c_expects(acknowledges):
    # HighTorque-Robotics/motor_fdcan_h730 src/motor/motor.c reads 03 <result> after 03 .. commands; the
    # mock answers 03 00 unless told not to.
    with probing(l_knee=knee(acknowledges=acknowledges)) as (mock, _):
        channel = mock.channels[KNEE.motor.port]
        with can.Bus(interface="virtual", channel=channel, protocol=can.CanProtocol.CAN_FD) as host:
            arbitration_id, data = encode_system_command(KNEE.motor.id, SetZero(), table=mock.table)
            host.send(can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=True, is_fd=True))
            mock.advance(mock.physics_dt)
            replies = [host.recv(0) for _ in range(3)]
    acks = [decode_acknowledgement(m.arbitration_id, m.data) for m in replies if m is not None]
    assert acks == ([Acknowledgement(KNEE.motor.id, 0)] if acknowledges else [])
