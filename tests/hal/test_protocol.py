"""HighTorque CAN codec: documented frames byte for byte, ranges, refusals, and fuzzed decoders.

Sources named in the tests: motor_fdcan_h730 is github.com/HighTorque-Robotics/motor_fdcan_h730, each file by its
path there.
"""

import contextlib
import math
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hiwalk.hal import protocol
from hiwalk.hal.protocol import (
    FD_LENGTHS,
    PAD_BYTE,
    REPORTED_ONLY_MODES,
    ChangeId,
    CommandTimeout,
    DataType,
    Fault,
    FirmwareTable,
    FrameKind,
    ManyAction,
    Mode,
    MotorCommand,
    MotorState,
    PeriodicReply,
    ProtocolError,
    Query,
    Reboot,
    SaveSettings,
    SetZero,
    StateRequest,
    Version,
    VersionItem,
    VersionLayout,
    VersionQuery,
    decode_acknowledgement,
    decode_classic_mit,
    decode_command,
    decode_enable_many,
    decode_mit_many,
    decode_model_reply,
    decode_reply,
    decode_system_command,
    decode_version_reply,
    describe_fault,
    encode_acknowledgement,
    encode_classic_mit,
    encode_command,
    encode_enable_many,
    encode_mit_many,
    encode_model_reply,
    encode_older_version_answer,
    encode_older_version_query,
    encode_reply,
    encode_system_command,
    encode_version_reply,
    fd_length,
    firmware_table,
    frame_kind,
    older_version_answer,
    older_version_query_target,
    parse_id,
    reply_id,
    send_id,
)

TAU = 2 * math.pi
V033 = firmware_table("hightorque-v0.3.3")
# A second, invented table: only to show that the codec takes every code and unit from its table.
OTHER = FirmwareTable(
    "other", {**V033.mode_codes, Mode.MIT: 0x30, Mode.BRAKE: 0x31},
    {Query.MODE_FAULT_COUNT: 0x0A, Query.STATE: 0x06, Query.STATE_TEMP: 0x0C}, min_version=Version(9, 0, 0))
INT16, INT32, FLOAT32 = DataType.INT16, DataType.INT32, DataType.FLOAT32


def rev(turns: float) -> float:
    """The documents give positions in output revolutions; the codec takes radians."""
    return turns * TAU


def frame(hex_bytes: str) -> bytes:
    return bytes.fromhex(hex_bytes)


# The documented numbers, restated independently of the codec: wire integer = SI value x units x factor.
WIRE_FACTOR = {  # field: (int16 factor, int32 factor, wire units per SI unit)
    "position": (1e4, 1e5, 1 / TAU),
    "velocity": (4e3, 1e5, 1 / TAU),
    "max_velocity": (4e3, 1e5, 1 / TAU),
    "acceleration": (1e3, 1e5, 1 / TAU),
    "torque": (1e2, 1e3, 1.0),
    "max_torque": (1e2, 1e3, 1.0),
    "voltage": (1e1, 1e3, 1.0),
    "current": (1e1, 1e3, 1.0),
    "kp": (1e1, 1e3, TAU),  # gains travel per revolution
    "kd": (1e1, 1e3, TAU),
    "temperature": (1e1, 1e3, 1.0),
    "current_d": (1e1, 1e3, 1.0),
    "current_q": (1e1, 1e3, 1.0),
}
LARGEST_WIRE_INT = {INT16: 2**15 - 1, INT32: 2**31 - 1}
MODE_FIELDS = {
    Mode.STOP: (),
    Mode.BRAKE: (),
    Mode.VOLT: ("voltage",),
    Mode.CUR: ("current",),
    Mode.TQE: ("torque",),
    Mode.VEL: ("velocity",),
    Mode.POS: ("position",),
    Mode.VEL_ACC: ("velocity", "acceleration"),
    Mode.POS_VEL_TQE: ("position", "max_velocity", "max_torque"),
    Mode.POS_VEL_ACC: ("position", "max_velocity", "acceleration"),
    Mode.MIT: ("position", "velocity", "torque", "kp", "kd"),
}
COMMAND_FIELDS = ("position", "velocity", "torque", "kp", "kd", "max_velocity", "max_torque", "acceleration",
                  "voltage", "current")
REPLY_FIELDS = {
    Query.STATE: ("position", "velocity", "torque"),
    Query.STATE_TEMP: ("temperature", "position", "velocity", "torque"),
    Query.CLASSIC_STATE: ("position", "velocity", "torque"),
    Query.CURRENTS: ("current_d", "current_q"),
}


def si_step(field: str, dtype: DataType) -> float:
    int16_factor, int32_factor, units_per_si = WIRE_FACTOR[field]
    return 1 / ((int16_factor if dtype is INT16 else int32_factor) * units_per_si)


def within_half_step(actual: float, expected: float, step: float) -> bool:
    """Rounding to the nearest wire step, allowing for float error at large magnitudes."""
    return abs(actual - expected) <= step / 2 + 1e-12 * abs(expected)


def mode_carrying(field: str) -> Mode:
    return next(mode for mode, fields in MODE_FIELDS.items() if field in fields)


# --- ids ---------------------------------------------------------------------------------------------------

@pytest.mark.parametrize(("dtype", "send", "reply"), [
    (INT16, 0x18001, 0x10100), (INT32, 0x28001, 0x20100), (FLOAT32, 0x38001, 0x30100)])
def test_documented_ids_of_motor_1(dtype, send, reply):
    assert send_id(1, dtype) == send
    assert reply_id(1, dtype) == reply


def test_mit_prefix_sets_bit_18():
    assert send_id(1, INT16, mit=True) == 0x58001
    assert send_id(126, INT16, mit=True) == 0x5807E


def test_id_fields_parse_back():
    command = parse_id(send_id(42, INT32))
    assert (command.is_command, command.dtype, command.target, command.sender, command.mit) == (
        True, INT32, 42, 0, False)
    reply = parse_id(reply_id(42, FLOAT32))
    assert (reply.is_command, reply.dtype, reply.sender, reply.target) == (False, FLOAT32, 42, 0)


@pytest.mark.parametrize("motor_id", [0, 128, -1, 255, True, 1.0])
def test_send_id_refuses_motor_ids_outside_1_to_126_and_broadcast(motor_id):
    with pytest.raises(ProtocolError, match="motor id"):
        send_id(motor_id, INT16)


def test_broadcast_is_a_target_but_never_a_reply_sender():
    assert send_id(0x7F, INT16) == 0x1807F
    with pytest.raises(ProtocolError, match=r"1\.\.126"):
        reply_id(0x7F, INT16)


@pytest.mark.parametrize("arbitration_id", [1 << 19, 0x1FFFFFFF, -1, 1 << 29])
def test_ids_with_reserved_bits_are_refused(arbitration_id):
    with pytest.raises(ProtocolError, match="bits 28:19"):
        parse_id(arbitration_id)


# --- documented command frames -----------------------------------------------------------------------------

DOCUMENTED_COMMANDS = [  # motor_fdcan_h730 FDCan_Protocol.md examples, all for motor 1 with query 0x0B
    (MotorCommand(Mode.STOP), INT16, "01 0B"),
    (MotorCommand(Mode.BRAKE), INT16, "18 0B"),
    (MotorCommand(Mode.VOLT, voltage=1.5), INT16, "19 0B 00 00 0F 00"),
    (MotorCommand(Mode.CUR, current=2.3), INT32, "1A 0B 00 00 00 00 FC 08 00 00 00 00"),  # 10 bytes + 2 pad
    (MotorCommand(Mode.TQE, torque=0.35), INT16, "1B 0B 23 00"),
    (MotorCommand(Mode.VEL, velocity=rev(0.1)), INT16, "1C 0B 90 01"),
    (MotorCommand(Mode.POS, position=rev(2.5)), INT32, "1D 0B 90 D0 03 00"),
    (MotorCommand(Mode.VEL_ACC, velocity=rev(0.1), acceleration=rev(1.0)), INT16, "1E 0B 90 01 E8 03"),
    (MotorCommand(Mode.POS_VEL_TQE, position=rev(0.5), max_velocity=rev(0.5), max_torque=1.0), INT32,
     "1F 0B 50 C3 00 00 50 C3 00 00 E8 03 00 00 00 00"),  # 14 bytes + 2 pad
    (MotorCommand(Mode.POS_VEL_ACC, position=rev(0.5), max_velocity=rev(0.5), acceleration=rev(0.1)), INT16,
     "20 0B 88 13 D0 07 64 00"),
    (MotorCommand(Mode.MIT, kp=10 / TAU, kd=1 / TAU), INT16, "21 0B 00 00 00 00 00 00 64 00 0A 00"),
    (MotorCommand(Mode.MIT, position=rev(1), kp=20 / TAU, kd=2 / TAU), INT16,
     "21 0B 10 27 00 00 00 00 C8 00 14 00"),
    (MotorCommand(Mode.MIT, position=rev(3), kp=30 / TAU, kd=3 / TAU), INT32,
     "21 0B E0 93 04 00 00 00 00 00 00 00 00 00 30 75 00 00 B8 0B 00 00 00 00"),  # 22 bytes + 2 pad
]


@pytest.mark.parametrize(("command", "dtype", "payload"), DOCUMENTED_COMMANDS)
def test_documented_commands_encode_byte_exact_and_decode_back(command, dtype, payload):
    arbitration_id, data = encode_command(1, command, table=V033, dtype=dtype)
    assert (arbitration_id, data) == (send_id(1, dtype), frame(payload))
    motor_id, decoded, query = decode_command(arbitration_id, data, table=V033)
    assert (motor_id, decoded.mode, query) == (1, command.mode, Query.STATE)
    for field in MODE_FIELDS[command.mode]:
        assert getattr(decoded, field) == pytest.approx(getattr(command, field), abs=si_step(field, dtype))


def test_hand_computed_mit_int16_command():
    command = MotorCommand(Mode.MIT, position=0.5, velocity=-1.0, torque=1.5, kp=30.0, kd=0.8)
    # position 0.5 rad / 2π = 0.0795775 rev x 1e4 = 795.8 -> 796 = 0x031C
    # velocity -1 rad/s / 2π = -0.159155 rev/s x 4e3 = -636.6 -> -637 = 0xFD83
    # torque 1.5 Nm x 100 = 150 = 0x0096
    # kp 30 Nm/rad x 2π = 188.496 Nm/rev x 10 = 1885.0 -> 1885 = 0x075D
    # kd 0.8 Nm·s/rad x 2π = 5.0265 Nm·s/rev x 10 = 50.3 -> 50 = 0x0032
    params = "1C 03 83 FD 96 00 5D 07 32 00"
    assert encode_command(5, command, table=V033) == (0x18005, frame("21 0B " + params))
    assert encode_command(5, command, table=OTHER) == (0x18005, frame("30 06 " + params))


def test_fd_lengths_and_padding():
    sizes = (0, 8, 9, 13, 21, 25, 33, 49, 64)
    assert [fd_length(size) for size in sizes] == [0, 8, 12, 16, 24, 32, 48, 64, 64]
    with pytest.raises(ProtocolError, match="64"):
        fd_length(65)
    _, data = encode_command(1, MotorCommand(Mode.TQE, torque=1.0), table=V033, dtype=FLOAT32)
    assert data == frame("1B 0B") + struct.pack("<f", 1.0)  # 6 bytes: valid as is, no padding
    _, data = encode_command(1, MotorCommand(Mode.MIT), table=V033, dtype=FLOAT32)
    assert len(data) == 24 and data[22:] == bytes([PAD_BYTE, PAD_BYTE])


def test_decoders_accept_unpadded_and_padded_forms_whatever_the_pad_holds():
    exact = frame("1F 0B 50 C3 00 00 50 C3 00 00 E8 03 00 00")
    for data in (exact, exact + b"\x00\x00", exact + b"\xaa\x55"):
        _, command, _ = decode_command(0x28001, data, table=V033)
        assert command.max_torque == pytest.approx(1.0)
    with pytest.raises(ProtocolError, match=r"15 bytes, expected 14 or 16"):
        decode_command(0x28001, exact + b"\x00", table=V033)


def test_broadcast_command_decodes_to_0x7f():
    arbitration_id, data = encode_command(0x7F, MotorCommand(Mode.BRAKE), table=V033)
    assert arbitration_id == 0x1807F
    assert decode_command(arbitration_id, data, table=V033)[0] == 0x7F


def test_fields_the_mode_does_not_carry_are_ignored_even_when_not_finite():
    # A stop built from the last MIT set-point must still go out (the e-stop path reuses commands).
    command = MotorCommand(Mode.STOP, position=math.nan, kp=1e9)
    assert encode_command(1, command, table=V033)[1] == frame("01 0B")


# --- ranges ------------------------------------------------------------------------------------------------

@settings(max_examples=300, deadline=None)
@given(
    mode=st.sampled_from(list(MODE_FIELDS)),
    dtype=st.sampled_from([INT16, INT32, DataType.ONE_TO_MANY_INT16]),
    fractions=st.lists(st.floats(-1.0, 1.0), min_size=5, max_size=5),
    table=st.sampled_from([V033, OTHER]),
)
def test_command_round_trip_over_the_full_integer_range(mode, dtype, fractions, table):
    wire_dtype = INT32 if dtype is INT32 else INT16
    values = {field: fraction * LARGEST_WIRE_INT[wire_dtype] * si_step(field, wire_dtype)
              for field, fraction in zip(MODE_FIELDS[mode], fractions, strict=False)}
    arbitration_id, data = encode_command(9, MotorCommand(mode, **values), table=table, dtype=dtype)
    assert len(data) in FD_LENGTHS
    motor_id, decoded, _ = decode_command(arbitration_id, data, table=table)
    assert (motor_id, decoded.mode) == (9, mode)
    for field in COMMAND_FIELDS:
        expected = values.get(field, 0.0)
        assert within_half_step(getattr(decoded, field), expected, si_step(field, wire_dtype))


@settings(max_examples=200, deadline=None)
@given(mode=st.sampled_from(list(MODE_FIELDS)),
       values=st.lists(st.floats(-1e30, 1e30, allow_nan=False), min_size=5, max_size=5))
def test_command_round_trip_in_float32_frames(mode, values):
    fields = dict(zip(MODE_FIELDS[mode], values, strict=False))
    arbitration_id, data = encode_command(2, MotorCommand(mode, **fields), table=V033, dtype=FLOAT32)
    _, decoded, _ = decode_command(arbitration_id, data, table=V033)
    for field, value in fields.items():
        assert getattr(decoded, field) == pytest.approx(value, rel=2**-23, abs=1e-37)


@pytest.mark.parametrize("dtype", [INT16, INT32])
@pytest.mark.parametrize("field", COMMAND_FIELDS)
def test_largest_value_encodes_and_the_next_step_is_refused(field, dtype):
    mode, step = mode_carrying(field), si_step(field, dtype)
    largest = LARGEST_WIRE_INT[dtype] * step
    for sign in (1, -1):
        arbitration_id, data = encode_command(1, MotorCommand(mode, **{field: sign * largest}), table=V033,
                                              dtype=dtype)
        decoded = decode_command(arbitration_id, data, table=V033)[1]
        assert getattr(decoded, field) == pytest.approx(sign * largest, rel=1e-12)
        # One step further is out of range (positive) or the firmware's 'unset' marker (negative).
        with pytest.raises(ProtocolError, match=field):
            encode_command(1, MotorCommand(mode, **{field: sign * (largest + step)}), table=V033, dtype=dtype)


def test_range_error_names_field_type_and_si_range():
    with pytest.raises(ProtocolError, match=r"position=21\.0 does not fit int16: range ±20\.58\d* rad"):
        encode_command(1, MotorCommand(Mode.POS, position=21.0), table=V033)


def test_a_value_that_overflows_once_scaled_is_a_range_error_not_a_crash():
    with pytest.raises(ProtocolError, match=r"torque=1\.79\d*e\+306 does not fit int16"):
        encode_command(1, MotorCommand(Mode.TQE, torque=1.797693134862316e306), table=V033)


def test_float32_overflow_is_refused_not_turned_into_infinity():
    encode_command(1, MotorCommand(Mode.TQE, torque=3e38), table=V033, dtype=FLOAT32)
    with pytest.raises(ProtocolError, match="overflows float32"):
        encode_command(1, MotorCommand(Mode.TQE, torque=1e39), table=V033, dtype=FLOAT32)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("dtype", [INT16, INT32, FLOAT32])
@pytest.mark.parametrize("field", COMMAND_FIELDS)
def test_non_finite_command_values_are_refused(field, dtype, bad):
    with pytest.raises(ProtocolError, match=f"{field}=.*not finite"):
        encode_command(1, MotorCommand(mode_carrying(field), **{field: bad}), table=V033, dtype=dtype)


def test_non_numbers_are_refused():
    with pytest.raises(ProtocolError, match="not a number"):
        encode_command(1, MotorCommand(Mode.TQE, torque="1.0"), table=V033)  # type: ignore[arg-type]


@pytest.mark.parametrize("mode", sorted(REPORTED_ONLY_MODES, key=lambda mode: mode.value))
def test_reported_only_modes_cannot_be_commanded(mode):
    with pytest.raises(ProtocolError, match="cannot be commanded"):
        encode_command(1, MotorCommand(mode), table=V033)


def test_reported_only_codes_in_a_command_are_refused():
    with pytest.raises(ProtocolError, match="FAULT cannot be commanded"):
        decode_command(0x18001, bytes([V033.mode_code(Mode.FAULT), 0x0B]), table=V033)
    # NONE's code 0x00 leads a query-only system command instead.
    with pytest.raises(ProtocolError, match="system command"):
        decode_command(0x18001, bytes([V033.mode_code(Mode.NONE), 0x0B]), table=V033)


# --- firmware tables ---------------------------------------------------------------------------------------

def test_only_real_firmware_tables_exist():
    # The hybrid "hightorque-new-protocol" took its codes from new_协议.txt but kept v0.3.3's ids.
    assert set(protocol.FIRMWARE_TABLES) == {"hightorque-v0.3.3"}
    assert V033.min_version == Version(0, 3, 3) and V033.fd


def test_the_older_protocols_mit_code_is_a_trapezoid_move_in_v033():
    # motor_fdcan_h730 new_协议.txt: MIT is 0x20 and the state query 0x06 in the older protocol; in v0.3.3
    # (motor_fdcan_h730 FDCan_Protocol.md table 1) 0x20 is POS_VEL_ACC, an 8-byte frame: a 12-byte one is refused.
    older_mit = frame("20 0C 00 00 00 00 00 00 64 00 0A 00")
    with pytest.raises(ProtocolError, match="POS_VEL_ACC command"):
        decode_command(0x18001, older_mit, table=V033)
    with pytest.raises(ProtocolError, match="unknown query code 0x06"):
        decode_reply(0x10100, frame("06 1B 00 00 00 00 00 00 00"), table=V033)


@pytest.mark.parametrize("table", [V033, OTHER])
def test_each_table_decodes_its_own_codes(table):
    for mode in MODE_FIELDS:
        arbitration_id, data = encode_command(3, MotorCommand(mode), table=table)
        assert data[0] == table.mode_code(mode)
        assert decode_command(arbitration_id, data, table=table)[1:] == (MotorCommand(mode), Query.STATE)


def test_a_query_missing_from_the_table_is_refused():
    with pytest.raises(ProtocolError, match="CLASSIC_STATE"):
        encode_command(1, MotorCommand(Mode.STOP), table=OTHER, query=Query.CLASSIC_STATE)


def test_unknown_firmware_name_lists_the_known_ones():
    with pytest.raises(ProtocolError, match=r"'hightorque-v9'.*known: hightorque-v0\.3\.3$"):
        firmware_table("hightorque-v9")


@pytest.mark.parametrize(("modes", "queries", "reason"), [
    ({Mode.STOP: 0x01, Mode.BRAKE: 0x01}, {Query.STATE: 0x0B}, "share a code"),
    ({Mode.STOP: 0x03}, {Query.STATE: 0x0B}, "system byte"),
    ({Mode.STOP: 0x01}, {Query.STATE: 0x04}, "version query"),
    ({Mode.STOP: 0x01, Mode.UNKNOWN: 0x7E}, {Query.STATE: 0x0B}, "UNKNOWN stands for"),
])
def test_inconsistent_tables_are_refused(modes, queries, reason):
    with pytest.raises(ProtocolError, match=reason):
        FirmwareTable("broken", modes, queries, min_version=Version(0, 3, 3))


def test_gain_unit_follows_the_table():
    per_radian = FirmwareTable("per-radian", V033.mode_codes, V033.query_codes, min_version=Version(0, 3, 3),
                               gains_per_revolution=False)
    command = MotorCommand(Mode.MIT, kp=10.0, kd=1.0)
    kp_kd = struct.unpack_from("<2h", encode_command(1, command, table=per_radian)[1], 8)
    assert kp_kd == (100, 10)
    assert struct.unpack_from("<2h", encode_command(1, command, table=V033)[1], 8) == (628, 63)


# --- replies -----------------------------------------------------------------------------------------------

def test_documented_state_reply():
    state = decode_reply(0x10100, frame("0B 1C 00 C8 00 90 01 03 00"), table=V033)
    assert (state.motor_id, state.mode, state.fault, state.query) == (1, Mode.VEL, 0, Query.STATE)
    assert state.position == pytest.approx(rev(0.02))
    assert state.velocity == pytest.approx(rev(0.1))
    assert state.torque == pytest.approx(0.03)
    assert state.temperature is None


def test_documented_temperature_reply():
    state = decode_reply(0x10100, frame("0C 1C 00 FA 00 C8 00 90 01 03 00"), table=V033)
    assert state.temperature == pytest.approx(25.0)
    assert state.position == pytest.approx(rev(0.02))


def test_encoded_state_reply_is_the_documented_one_padded_to_12_bytes():
    state = MotorState(1, Mode.VEL, 0, position=rev(0.02), velocity=rev(0.1), torque=0.03)
    assert encode_reply(state, table=V033) == (0x10100, frame("0B 1C 00 C8 00 90 01 03 00 00 00 00"))


def test_classic_state_reply_fits_8_bytes_and_has_no_mode():
    state = MotorState(4, None, Fault.UNDER_VOLTAGE, position=-1.0, velocity=2.0, torque=-3.0,
                       query=Query.CLASSIC_STATE)
    arbitration_id, data = encode_reply(state, table=V033, query=Query.CLASSIC_STATE)
    assert (arbitration_id, len(data), data[:2]) == (0x10400, 8, frame("0E 12"))
    decoded = decode_reply(arbitration_id, data, table=V033)
    assert decoded.mode is None and decoded.fault == Fault.UNDER_VOLTAGE
    assert decoded.torque == pytest.approx(-3.0)


@settings(max_examples=300, deadline=None)
@given(
    query=st.sampled_from(list(REPLY_FIELDS)),
    dtype=st.sampled_from([INT16, INT32]),
    fractions=st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4),
    mode=st.sampled_from(list(Mode)),
    fault=st.integers(0, 255),
    motor_id=st.integers(1, 126),
)
def test_reply_round_trip_over_the_full_range(query, dtype, fractions, mode, fault, motor_id):
    values = {field: fraction * LARGEST_WIRE_INT[dtype] * si_step(field, dtype)
              for field, fraction in zip(REPLY_FIELDS[query], fractions, strict=False)}
    mode_or_none = None if query is Query.CLASSIC_STATE else mode
    mode_code = 0x16 if mode_or_none is Mode.UNKNOWN else None  # a byte v0.3.3's table does not name
    state = MotorState(motor_id, mode_or_none, fault, query=query, mode_code=mode_code, **values)
    decoded = decode_reply(*encode_reply(state, table=V033, query=query, dtype=dtype), table=V033)
    header = (decoded.motor_id, decoded.mode, decoded.fault, decoded.query)
    assert header == (motor_id, mode_or_none, fault, query)
    for field, value in values.items():
        assert within_half_step(getattr(decoded, field), value, si_step(field, dtype))


@pytest.mark.parametrize(("dtype", "count"), [(INT16, 0xFFFF), (INT32, 0xFFFFFFFF), (FLOAT32, 0xFFFFFFFF)])
def test_count_reply_carries_an_unsigned_count_as_wide_as_the_frame(dtype, count):
    state = MotorState(2, Mode.MIT, 0, count=count, query=Query.MODE_FAULT_COUNT)
    arbitration_id, data = encode_reply(state, table=V033, query=Query.MODE_FAULT_COUNT, dtype=dtype)
    decoded = decode_reply(arbitration_id, data, table=V033)
    assert (decoded.count, decoded.position) == (count, None)
    with pytest.raises(ProtocolError, match="count"):
        encode_reply(MotorState(2, Mode.MIT, 0, count=count + 1), table=V033, query=Query.MODE_FAULT_COUNT,
                     dtype=dtype)


def test_temperature_range_in_int16_replies():
    hot = MotorState(1, Mode.MIT, 0, 0.0, 0.0, 0.0, temperature=3276.7)
    assert decode_reply(*encode_reply(hot, table=V033, query=Query.STATE_TEMP), table=V033).temperature == (
        pytest.approx(3276.7))
    with pytest.raises(ProtocolError, match="temperature"):
        encode_reply(MotorState(1, Mode.MIT, 0, 0.0, 0.0, 0.0, temperature=3276.8), table=V033,
                     query=Query.STATE_TEMP)


@pytest.mark.parametrize("bad", [math.nan, math.inf])
@pytest.mark.parametrize("field", ["position", "velocity", "torque", "temperature"])
def test_non_finite_reply_values_are_refused(field, bad):
    values = {"position": 0.0, "velocity": 0.0, "torque": 0.0, "temperature": 30.0, field: bad}
    with pytest.raises(ProtocolError, match="not finite"):
        encode_reply(MotorState(1, Mode.MIT, 0, **values), table=V033, query=Query.STATE_TEMP)


def test_reply_needs_the_fields_its_query_carries():
    with pytest.raises(ProtocolError, match="temperature"):
        encode_reply(MotorState(1, Mode.MIT, 0, 0.0, 0.0, 0.0), table=V033, query=Query.STATE_TEMP)
    with pytest.raises(ProtocolError, match="mode"):
        encode_reply(MotorState(1, None, 0, 0.0, 0.0, 0.0), table=V033)
    with pytest.raises(ProtocolError, match="fault"):
        encode_reply(MotorState(1, Mode.MIT, 256, 0.0, 0.0, 0.0), table=V033)


def test_fault_mode_is_readable_so_the_fault_code_reaches_the_host():
    data = frame("0B 04 14 00 00 00 00 00 00")
    state = decode_reply(0x10300, data, table=V033)
    assert (state.mode, state.fault) == (Mode.FAULT, Fault.MOTOR_OVER_TEMPERATURE)


def test_unset_marker_in_a_reply_is_refused():
    with pytest.raises(ProtocolError, match="unset"):
        decode_reply(0x10100, frame("0B 1C 00 00 80 00 00 00 00"), table=V033)
    with pytest.raises(ProtocolError, match="unset"):
        decode_reply(0x30100, frame("0B 1C 00") + struct.pack("<3f", math.nan, 0, 0) + b"\x00", table=V033)


@pytest.mark.parametrize(("arbitration_id", "data", "reason"), [
    (0x18001, "0B 1C 00 C8 00 90 01 03 00", "not a motor reply"),  # a command id
    (0x10000, "0B 1C 00 C8 00 90 01 03 00", "motor id 0"),  # sender 0 is the host
    (0x10180, "0B 1C 00 C8 00 90 01 03 00", "not a motor reply"),  # one-to-many flag
    (0x10100, "0B 1C 00 C8 00 90 01 03", "8 bytes"),
    (0x10100, "0F 1C 00 C8 00 90 01 03 00", "unknown query"),
    (0x10100, "0D 1C 00 C8 00 90 01 03 00", r"CURRENTS reply \(int16\): 9 bytes, expected 7"),
    (0x10100, "", "empty"),
])
def test_malformed_replies_are_refused_with_the_reason(arbitration_id, data, reason):
    with pytest.raises(ProtocolError, match=reason):
        decode_reply(arbitration_id, frame(data), table=V033)


@pytest.mark.parametrize(("arbitration_id", "data", "reason"), [
    (0x10101, "1C 0B 90 01", "not a motor command"),  # reply direction
    (0x18000, "1C 0B 90 01", "motor 0"),
    (0x18081, "1C 0B 90 01", "not a motor command"),  # one-to-many
    (0x58001, "1C 0B 90 01", "not a motor command"),  # CAN-MIT
    (0x18001, "1C", "at least 2"),
    (0x18001, "1C 0B 90", "expected 4"),
    (0x18001, "42 0B 90 01", "unknown mode code 0x42"),
    (0x18001, "1C 0F 90 01", "unknown query code 0x0F"),
    (0x18001, "03 03 01", "system command"),
])
def test_malformed_commands_are_refused_with_the_reason(arbitration_id, data, reason):
    with pytest.raises(ProtocolError, match=reason):
        decode_command(arbitration_id, frame(data), table=V033)


# --- one-to-many -------------------------------------------------------------------------------------------

def test_mit_many_layout_byte_for_byte():
    commands = {
        1: MotorCommand(Mode.MIT, position=rev(0.5), velocity=rev(0.25), torque=1.0, kp=10 / TAU, kd=1 / TAU),
        8: MotorCommand(Mode.MIT, torque=-2.0),
    }
    (first_id, first), (second_id, second) = encode_mit_many(commands, table=V033)
    assert (first_id, second_id) == (0x18098, 0x18099)  # motors 1-6, then 7-12
    unset_slot = frame("00 80") * 5
    # 5000 = 0x1388, 0.25 rev/s x 4000 = 1000 = 0x03E8, 100, kp 100, kd 10
    assert first == frame("88 13 E8 03 64 00 64 00 0A 00") + unset_slot * 5 + frame("00 00 00 0B")
    # motor 8 is slot 1 of block 0x99; torque -200 = 0xFF38
    motor_8 = frame("00 00 00 00 38 FF 00 00 00 00")
    assert second == unset_slot + motor_8 + unset_slot * 4 + frame("00 00 00 0B")
    decoded_first, query = decode_mit_many(first_id, first, table=V033)
    assert query is Query.STATE and list(decoded_first) == [1]
    assert decoded_first[1].position == pytest.approx(rev(0.5))
    assert decoded_first[1].kd == pytest.approx(1 / TAU)
    assert decode_mit_many(second_id, second, table=V033)[0] == {8: MotorCommand(Mode.MIT, torque=-2.0)}


def test_mit_many_addresses_all_30_motors_in_five_frames():
    commands = {motor_id: MotorCommand(Mode.MIT, torque=motor_id / 10) for motor_id in range(1, 31)}
    frames = encode_mit_many(commands, table=OTHER, query=Query.STATE_TEMP)
    assert [arbitration_id for arbitration_id, _ in frames] == [0x18098, 0x18099, 0x1809A, 0x1809B, 0x1809C]
    decoded: dict[int, MotorCommand] = {}
    for arbitration_id, data in frames:
        assert frame_kind(arbitration_id, data) is FrameKind.MIT_MANY
        block, query = decode_mit_many(arbitration_id, data, table=OTHER)
        assert query is Query.STATE_TEMP and len(data) == 64
        decoded |= block
    assert {motor_id: command.torque for motor_id, command in decoded.items()} == pytest.approx(
        {motor_id: motor_id / 10 for motor_id in range(1, 31)})


@pytest.mark.parametrize(("commands", "reason"), [
    ({31: MotorCommand(Mode.MIT)}, "1..30"),
    ({0: MotorCommand(Mode.MIT)}, "1..30"),
    ({2: MotorCommand(Mode.POS)}, "not POS"),
    ({2: MotorCommand(Mode.MIT, kd=math.nan)}, "motor 2 kd"),
    ({2: MotorCommand(Mode.MIT, torque=330.0)}, "motor 2 torque"),
])
def test_mit_many_refuses(commands, reason):
    with pytest.raises(ProtocolError, match=reason):
        encode_mit_many(commands, table=V033)


def test_mit_many_slot_with_some_unset_fields_is_refused():
    data = bytearray(encode_mit_many({1: MotorCommand(Mode.MIT)}, table=V033)[0][1])
    data[0:2] = b"\x00\x80"  # position unset, the other four fields set
    with pytest.raises(ProtocolError, match="position holds the firmware's 'unset' marker"):
        decode_mit_many(0x18098, bytes(data), table=V033)


def test_enable_many_frame_byte_for_byte_and_back():
    arbitration_id, data = encode_enable_many(ManyAction.STOP, [1, 3, 30], table=V033)
    assert arbitration_id == 0x18085
    assert data == bytes([1, 0, 1] + [0] * 26 + [1]) + bytes([PAD_BYTE]) + frame("0B")  # 31 bytes -> 32
    assert frame_kind(arbitration_id, data) is FrameKind.ENABLE_MANY
    assert decode_enable_many(arbitration_id, data, table=V033) == (ManyAction.STOP, frozenset({1, 3, 30}),
                                                                    Query.STATE)
    assert encode_enable_many(ManyAction.BRAKE, [2], table=V033)[0] == 0x18086
    nobody = encode_enable_many(ManyAction.SET_ZERO, [], table=OTHER)
    assert decode_enable_many(*nobody, table=OTHER)[1] == frozenset()


def test_enable_many_refusals():
    with pytest.raises(ProtocolError, match=r"1\.\.30"):
        encode_enable_many(ManyAction.BRAKE, [31], table=V033)
    with pytest.raises(ProtocolError, match="0 or 1"):
        decode_enable_many(0x18086, bytes([2] + [0] * 29 + [0, 0x0B]), table=V033)
    with pytest.raises(ProtocolError, match="not an enable block"):
        decode_enable_many(0x18098, bytes(32), table=V033)
    with pytest.raises(ProtocolError, match="not supported"):
        frame_kind(0x18080, bytes(64))  # single-field position block: not implemented


# --- system commands, versions ------------------------------------------------------------------------------

@pytest.mark.parametrize(("command", "payload"), [
    (CommandTimeout(500), "05 1F F4 01"),  # the documented 500 ms example
    (CommandTimeout(20), "05 1F 14 00"),
    (CommandTimeout(32767), "05 1F FF 7F"),
    (Reboot(), "03 03 01"),
    (SaveSettings(), "03 03 02"),
    (SetZero(), "03 03 03"),
    (ChangeId(2), "03 03 04 02"),
    (PeriodicReply(Query.STATE, 1000), "03 00 05 0B E8 03 00 00"),
    (PeriodicReply(Query.STATE_TEMP, 0), "03 00 05 0C 00 00 00 00"),
    (VersionQuery(VersionItem.FIRMWARE), "00 04"),
    (VersionQuery(VersionItem.HARDWARE), "00 05"),
    (VersionQuery(VersionItem.MODEL), "00 07"),
    (StateRequest(Query.STATE), "00 0B"),
])
def test_system_commands_byte_exact_and_back(command, payload):
    arbitration_id, data = encode_system_command(1, command, table=V033)
    assert (arbitration_id, data) == (0x18001, frame(payload))
    assert frame_kind(arbitration_id, data) is FrameKind.SYSTEM_COMMAND
    assert decode_system_command(arbitration_id, data, table=V033) == (1, command)


def test_state_request_may_use_any_data_type_other_system_commands_only_int16():
    arbitration_id, data = encode_system_command(3, StateRequest(Query.STATE), table=OTHER, dtype=INT32)
    assert (arbitration_id, data) == (0x28003, frame("00 06"))
    assert parse_id(arbitration_id).dtype is INT32  # the motor answers in the request's data type
    with pytest.raises(ProtocolError, match="int16"):
        encode_system_command(3, Reboot(), table=V033, dtype=INT32)
    with pytest.raises(ProtocolError, match="int16"):
        decode_system_command(0x28003, frame("03 03 01"), table=V033)


@pytest.mark.parametrize(("motor_id", "command", "reason"), [
    (1, CommandTimeout(0), "timeout_ms"),
    (1, CommandTimeout(32768), "timeout_ms"),
    (1, PeriodicReply(Query.STATE, 99), "period_us"),
    (1, PeriodicReply(Query.STATE, 2**32), "period_us"),
    (1, ChangeId(0), "motor id"),
    (1, ChangeId(127), "motor id"),
    (0x7F, ChangeId(5), "broadcast"),
])
def test_system_command_values_are_checked(motor_id, command, reason):
    with pytest.raises(ProtocolError, match=reason):
        encode_system_command(motor_id, command, table=V033)


def test_periodic_reply_lower_bound_is_100_us():
    _, data = encode_system_command(1, PeriodicReply(Query.STATE, 100), table=V033)
    assert data[4:] == frame("64 00 00 00")


@pytest.mark.parametrize(("data", "reason"), [
    ("03 07", "unknown system command"),
    ("05 1E F4 01", "unknown system command"),
    ("05 1F 00 00", "timeout_ms"),
    ("03 03 04 00", "motor id"),
    ("03 00 05 0B 10 00 00 00", "period_us"),
    ("00 0F", "unknown query"),
    ("00", "expected 2"),
])
def test_malformed_system_commands_are_refused(data, reason):
    with pytest.raises(ProtocolError, match=reason):
        decode_system_command(0x18001, frame(data), table=V033)


# Identification replies. Sources: motor_fdcan_h730 FDCan_Protocol.md section 3.2 (the packed layout and
# the 5036_02 example) and motor_fdcan_h730 src/motor/motor.c motor_process_state, in its revisions
# (version bytes, ASCII and nibble models, 03 acknowledgements).

def test_version_reply_bytes_layout_as_motor_c_parses_it():
    # motor_fdcan_h730 src/motor/motor.c: item code, then patch, minor, major, one byte each: 04 08 01 00 is 0.1.8.
    reply = decode_version_reply(0x10100, frame("04 08 01 00"))
    assert (reply.motor_id, reply.item, reply.version) == (1, VersionItem.FIRMWARE, Version(0, 1, 8))
    assert reply.layout is VersionLayout.BYTES
    assert frame_kind(0x10100, frame("04 08 01 00")) is FrameKind.VERSION_REPLY
    hardware = decode_version_reply(0x10300, frame("05 00 02 01"))  # the same source, item 05: hardware
    assert (hardware.motor_id, hardware.item, hardware.version) == (3, VersionItem.HARDWARE, Version(1, 2, 0))
    assert encode_version_reply(1, VersionItem.FIRMWARE, Version(0, 1, 8)) == (0x10100, frame("04 08 01 00"))


def test_version_reply_packed_layout_as_fdcan_protocol_md_gives_it():
    # motor_fdcan_h730 FDCan_Protocol.md 3.2: byte 1 B5, byte 2 02 (03: hardware), byte 3 patch and minor's high
    # nibble, byte 4 major and minor's low nibble; motor_fdcan_h730 src/motor/motor.c (older revision)
    # reads 00 B5 02 03 03 as 0.3.3, where hiwalk read 0.48.3.
    reply = decode_version_reply(0x10100, frame("00 B5 02 03 03"))
    assert (reply.item, reply.version, reply.layout) == (VersionItem.FIRMWARE, Version(0, 3, 3),
                                                         VersionLayout.PACKED)
    assert decode_version_reply(0x10100, frame("00 B5 03 01 12")).version == Version(1, 2, 1)
    assert decode_version_reply(0x10100, frame("00 B5 03 01 12")).item is VersionItem.HARDWARE
    # A minor of 16 and more needs both nibbles, which the SDK's parser ORs unshifted; the table's reading:
    assert decode_version_reply(0x10100, frame("00 B5 02 13 02")).version == Version(0, 0x12, 3)
    packed = encode_version_reply(1, VersionItem.FIRMWARE, Version(0, 3, 3), VersionLayout.PACKED)
    assert packed == (0x10100, frame("00 B5 02 03 03"))
    for version in (Version(15, 255, 15), Version(0, 17, 9)):
        for layout in VersionLayout:
            assert decode_version_reply(*encode_version_reply(9, VersionItem.HARDWARE, version, layout)).version \
                == version


def test_version_reply_refusals():
    with pytest.raises(ProtocolError, match="minor"):
        encode_version_reply(1, VersionItem.FIRMWARE, Version(1, 256, 0))
    with pytest.raises(ProtocolError, match=r"major.*packed"):
        encode_version_reply(1, VersionItem.FIRMWARE, Version(16, 0, 0), VersionLayout.PACKED)
    with pytest.raises(ProtocolError, match="encode_model_reply"):
        encode_version_reply(1, VersionItem.MODEL, Version(1, 0, 0))
    for data in ("04 B4 02 36 30", "04 08 01", "00 B5 04 03 03", "04 08 01 00 00"):
        with pytest.raises(ProtocolError, match="not a version reply"):
            decode_version_reply(0x10100, frame(data))


def test_model_reply_ascii_as_fdcan_protocol_md_shows_it():
    # motor_fdcan_h730 FDCan_Protocol.md 3.2 and src/motor/motor.c: 07, the length, then the model's ASCII.
    motor_id, model = decode_model_reply(0x10700, frame("07 07 35 30 33 36 5F 30 32"))
    assert (motor_id, str(model), model.is_ascii) == (7, "5036_02", True)
    assert model.matches("5036_02") and not model.matches("5036") and not model.matches("5047_36")
    assert encode_model_reply(7, "5036_02") == (0x10700, frame("07 07 35 30 33 36 5F 30 32 00 00 00"))
    assert frame_kind(0x10700, frame("07 07 35 30 33 36 5F 30 32")) is FrameKind.MODEL_REPLY


def test_model_reply_low_nibbles_as_the_older_parser_reads_them():
    # motor_fdcan_h730 src/motor/motor.c (older revision) keeps each byte's low nibble as a hex digit: 0x5F reads F.
    motor_id, model = decode_model_reply(0x10200, frame("07 07 05 00 04 07 0F 03 06"))
    assert (motor_id, str(model), model.is_ascii) == (2, "5047_36", False)
    assert model.matches("5047_36") and not model.matches("5047_32")
    assert encode_model_reply(2, "5047_36", nibbles=True)[1][:9] == frame("07 07 05 00 04 07 0F 03 06")


def test_model_reply_refusals():
    for data, reason in (("07 00", "length byte 0"), ("07 05 35 30", "expected 7"), ("06 01 35", "not a model")):
        with pytest.raises(ProtocolError, match=reason):
            decode_model_reply(0x10200, frame(data))
    with pytest.raises(ProtocolError, match="printable ASCII"):
        encode_model_reply(2, "50\n7")


def test_acknowledgements_as_motor_c_parses_them():
    # motor_fdcan_h730 src/motor/motor.c: 03 then a result byte, 0 done, else the reason, after 03 .. system commands.
    done = decode_acknowledgement(0x10400, frame("03 00"))
    failed = decode_acknowledgement(0x10400, frame("03 01"))
    assert (done.motor_id, done.ok, failed.ok, failed.result) == (4, True, False, 1)
    assert frame_kind(0x10400, frame("03 01")) is FrameKind.ACKNOWLEDGEMENT
    assert encode_acknowledgement(4) == (0x10400, frame("03 00"))
    with pytest.raises(ProtocolError, match="expected 2"):
        decode_acknowledgement(0x10400, frame("03 00 00"))


def test_currents_reply_keeps_mode_and_fault():
    # motor_fdcan_h730 src/hightorque_fdcan/hightorque_fdcan.c: 0x0D asks for the d/q currents; src/motor/motor.c:
    # 0D, mode, fault, i_d, i_q (current x10 in int16, x1000 in int32: FDCan_Protocol.md table 4).
    state = decode_reply(0x10100, frame("0D 21 00 F6 FF 2C 01"), table=V033)
    assert (state.query, state.mode, state.fault) == (Query.CURRENTS, Mode.MIT, 0)
    assert (state.current_d, state.current_q) == (pytest.approx(-1.0), pytest.approx(30.0))
    assert state.position is None
    state32 = decode_reply(0x20100, frame("0D 21 00 18 FC FF FF 30 75 00 00 00"), table=V033)
    assert (state32.current_d, state32.current_q) == (pytest.approx(-1.0), pytest.approx(30.0))


def test_a_mode_byte_the_table_lacks_keeps_the_state():
    # 0x16 sits between FAULT and BRAKE in v0.3.3's enum, unnamed by the documents: reported, not fatal.
    state = decode_reply(0x10100, frame("0B 16 00 C8 00 90 01 03 00"), table=V033)
    assert (state.mode, state.mode_code) == (Mode.UNKNOWN, 0x16)
    assert (state.position, state.velocity, state.torque) == (pytest.approx(rev(0.02)), pytest.approx(rev(0.1)),
                                                              pytest.approx(0.03))
    assert decode_reply(0x10100, frame("0B 1C 00 C8 00 90 01 03 00"), table=V033).mode_code == 0x1C
    assert encode_reply(state, table=V033)[1][:9] == frame("0B 16 00 C8 00 90 01 03 00")
    with pytest.raises(ProtocolError, match="mode_code the table lacks"):
        encode_reply(MotorState(1, Mode.UNKNOWN, 0, 0.0, 0.0, 0.0, mode_code=0x21), table=V033)
    with pytest.raises(ProtocolError, match="unknown mode code 0x16"):
        decode_command(0x18001, frame("16 0B"), table=V033)


def test_the_older_protocols_version_query_and_answer():
    # motor_fdcan_h730 new_协议.txt (SDK 3.3.6): int16 ids 0x08000 | id, its version query is 15 B5 02.
    assert encode_older_version_query(3) == (0x08003, frame("15 B5 02"))
    assert older_version_query_target(0x08003, frame("15 B5 02")) == 3
    assert older_version_query_target(0x18003, frame("15 B5 02")) is None
    assert older_version_query_target(0x08003, frame("00 04")) is None
    answer = encode_older_version_answer(3, Version(3, 9, 1))
    assert answer == (0x00300, frame("00 B5 02 01 39"))
    assert older_version_answer(*answer) == (3, Version(3, 9, 1))
    assert older_version_answer(0x08300, frame("25 B5 02 01 39")) == (3, Version(3, 9, 1))
    assert older_version_answer(0x00300, frame("0B 1C 00 C8 00")) is None


# --- classic CAN-MIT frame ---------------------------------------------------------------------------------

def test_classic_mit_hand_computed_packing():
    # position 1 rev:     (1 + 3.2768) x 65536 / 6.5536 = 42768 = 0xA710 -> b0 0x10, b1 0xA7
    # velocity 2.5 rev/s: (2.5 + 10) x 4096 / 20 = 2560 = 0xA00        -> b2 0x00, vel[11:8] 0xA
    # torque 7 Nm:        (7 + 100) x 4096 / 200 = 2191.4 -> 0x88F     -> tqe[3:0] 0xF, b4 = tqe[11:4] 0x88
    # kp 50 Nm/rev:       (50 + 800) x 4096 / 1600 = 2176 = 0x880      -> b5 0x80, kp[11:8] 0x8
    # kd 2 Nm·s/rev:      (2 + 200) x 4096 / 400 = 2068.5 -> 0x814     -> kd[3:0] 0x4, b7 = kd[11:4] 0x81
    # b3 = 0xA | 0xF << 4 = 0xFA, b6 = 0x8 | 0x4 << 4 = 0x48
    assert encode_classic_mit(3, rev(1), rev(2.5), 7.0, 50 / TAU, 2 / TAU) == (
        0x58003, frame("10 A7 00 FA 88 80 48 81"))


def test_classic_mit_zero_is_mid_scale():
    assert encode_classic_mit(1, 0.0, 0.0, 0.0, 0.0, 0.0)[1] == frame("00 80 00 08 80 00 08 80")


CLASSIC = {  # field: (bits, half range in wire units, wire units per SI unit)
    "position": (16, 3.2768, 1 / TAU),
    "velocity": (12, 10.0, 1 / TAU),
    "torque": (12, 100.0, 1.0),
    "kp": (12, 800.0, TAU),
    "kd": (12, 200.0, TAU),
}


def classic_step(field: str) -> float:
    bits, half, units_per_si = CLASSIC[field]
    return 2 * half / 2**bits / units_per_si


@settings(max_examples=300, deadline=None)
@given(fractions=st.lists(st.floats(-1.0, 1.0), min_size=5, max_size=5), motor_id=st.integers(1, 127))
def test_classic_mit_round_trip_over_the_full_range(fractions, motor_id):
    values = {}
    for (field, (_, half, units_per_si)), fraction in zip(CLASSIC.items(), fractions, strict=True):
        values[field] = fraction * (half / units_per_si - classic_step(field))
    arbitration_id, data = encode_classic_mit(motor_id, **values)
    assert frame_kind(arbitration_id, data) is FrameKind.CLASSIC_MIT
    decoded_id, command = decode_classic_mit(arbitration_id, data)
    assert (decoded_id, command.mode) == (motor_id, Mode.MIT)
    for field, value in values.items():
        assert within_half_step(getattr(command, field), value, classic_step(field))


@pytest.mark.parametrize("field", CLASSIC)
def test_classic_mit_boundaries(field):
    _, half, units_per_si = CLASSIC[field]
    top, bottom = half / units_per_si - classic_step(field), -half / units_per_si
    zeros = dict.fromkeys(CLASSIC, 0.0)
    for inside in (top, bottom):
        command = decode_classic_mit(*encode_classic_mit(1, **{**zeros, field: inside}))[1]
        assert getattr(command, field) == pytest.approx(inside)
    for outside in (top + classic_step(field), bottom - classic_step(field)):
        with pytest.raises(ProtocolError, match=f"{field}=.*outside the CAN-MIT range"):
            encode_classic_mit(1, **{**zeros, field: outside})
    with pytest.raises(ProtocolError, match="not finite"):
        encode_classic_mit(1, **{**zeros, field: math.nan})


def test_classic_mit_frame_checks():
    with pytest.raises(ProtocolError, match="expected 8"):
        decode_classic_mit(0x58001, bytes(7))
    with pytest.raises(ProtocolError, match="not a CAN-MIT frame"):
        decode_classic_mit(0x18001, bytes(8))
    with pytest.raises(ProtocolError, match="int16"):
        decode_classic_mit(0x68001, bytes(8))


# --- faults ------------------------------------------------------------------------------------------------

def test_fault_codes_match_the_documented_table():
    assert Fault.NONE == 0
    assert [int(fault) for fault in Fault if fault is not Fault.NONE] == list(range(0x0A, 0x17))
    assert (Fault.OVER_VOLTAGE, Fault.COMMUNICATION_TIMEOUT) == (0x11, 0x15)


def test_describe_fault_known_and_unknown():
    assert describe_fault(0) == "no fault (0x00)"
    assert "motor over-temperature" in describe_fault(0x14)
    assert "MOSFET" in describe_fault(Fault.MOSFET_OVER_TEMPERATURE)
    assert describe_fault(0x42) == "unknown fault 0x42"


# --- fuzz --------------------------------------------------------------------------------------------------

DECODERS = [
    lambda arbitration_id, data, table: decode_command(arbitration_id, data, table=table),
    lambda arbitration_id, data, table: decode_reply(arbitration_id, data, table=table),
    lambda arbitration_id, data, table: decode_mit_many(arbitration_id, data, table=table),
    lambda arbitration_id, data, table: decode_enable_many(arbitration_id, data, table=table),
    lambda arbitration_id, data, table: decode_system_command(arbitration_id, data, table=table),
    lambda arbitration_id, data, table: decode_classic_mit(arbitration_id, data, table=table),
    lambda arbitration_id, data, table: decode_version_reply(arbitration_id, data),
    lambda arbitration_id, data, table: decode_model_reply(arbitration_id, data),
    lambda arbitration_id, data, table: str(decode_model_reply(arbitration_id, data)[1]),
    lambda arbitration_id, data, table: decode_acknowledgement(arbitration_id, data),
    lambda arbitration_id, data, table: older_version_answer(arbitration_id, data),
    lambda arbitration_id, data, table: frame_kind(arbitration_id, data),
    lambda arbitration_id, data, table: parse_id(arbitration_id),
]
KNOWN_IDS = [0x18001, 0x28001, 0x38001, 0x08001, 0x1807F, 0x10100, 0x20100, 0x30100, 0x00100, 0x58001,
             0x18098, 0x1809C, 0x1809D, 0x18085, 0x18088, 0x18080]
CODES = sorted({*V033.mode_codes.values(), *V033.query_codes.values(), *OTHER.mode_codes.values(),
                *OTHER.query_codes.values(), 0x03, 0x05, 0x07, 0xB5})
ids = st.one_of(st.integers(0, 2**29 - 1), st.integers(0, 2**19 - 1), st.sampled_from(KNOWN_IDS))
payloads = st.one_of(
    st.binary(max_size=64),
    st.builds(lambda a, b, rest: bytes([a, b]) + rest, st.sampled_from(CODES), st.sampled_from(CODES),
              st.binary(max_size=62)),
    st.builds(lambda body: body + bytes(64 - len(body)), st.binary(max_size=64)),
)
VALID_FRAMES = [
    *(encode_command(1, command, table=V033, dtype=dtype) for command, dtype, _ in DOCUMENTED_COMMANDS),
    *(encode_reply(MotorState(2, Mode.MIT, 0, 1.0, 2.0, 3.0, 40.0, 5, current_d=1.0, current_q=-2.0), table=V033,
                   query=query, dtype=dtype)
      for query in Query for dtype in DataType),
    *encode_mit_many({1: MotorCommand(Mode.MIT, torque=1.0), 30: MotorCommand(Mode.MIT)}, table=V033),
    encode_enable_many(ManyAction.BRAKE, [1, 2], table=V033),
    encode_system_command(1, PeriodicReply(Query.STATE, 500), table=V033),
    encode_system_command(1, ChangeId(4), table=V033),
    encode_system_command(1, CommandTimeout(100), table=V033),
    encode_version_reply(1, VersionItem.HARDWARE, Version(1, 2, 3)),
    encode_version_reply(1, VersionItem.FIRMWARE, Version(0, 3, 3), VersionLayout.PACKED),
    encode_model_reply(1, "4438_32"),
    encode_model_reply(1, "4438_32", nibbles=True),
    encode_acknowledgement(1, 1),
    encode_classic_mit(1, 0.1, 0.2, 0.3, 0.4, 0.5),
]


@st.composite
def mutated_frames(draw):
    """A valid frame with a few bytes changed, cut short or extended: reaches the decoders' deep paths."""
    arbitration_id, data = draw(st.sampled_from(VALID_FRAMES))
    data = bytearray(data)
    for _ in range(draw(st.integers(0, 3))):
        if data:
            data[draw(st.integers(0, len(data) - 1))] = draw(st.integers(0, 255))
    change = draw(st.sampled_from(["none", "none", "cut", "extend"]))
    if change == "cut":
        data = data[:draw(st.integers(0, len(data)))]
    elif change == "extend":
        data += draw(st.binary(max_size=64 - len(data)))
    other_id = draw(st.booleans()) and draw(st.booleans())
    return (draw(ids) if other_id else arbitration_id), bytes(data)


@settings(max_examples=1500, deadline=None)
@given(frame=st.one_of(st.tuples(ids, payloads), mutated_frames()), table=st.sampled_from([V033, OTHER]))
def test_decoders_raise_nothing_but_protocol_error(frame, table):
    arbitration_id, data = frame
    for decoder in DECODERS:
        with contextlib.suppress(ProtocolError):
            decoder(arbitration_id, data, table)


# The compiled words (one struct call per frame) against the word-by-word reference they must equal.

_LAYOUTS = [*protocol._COMMAND_LAYOUT.values(), *(layout for _, layout in protocol._REPLY_LAYOUT.values())]
_WIRES = sorted(set(protocol._WIRE.values()), key=lambda wire: wire.name)
_WORD_VALUES = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.floats(-40.0, 40.0),
                         st.integers(-5, 70_000), st.just("1.0"))


def _outcome(action):
    try:
        return action()
    except ProtocolError as error:
        return f"ProtocolError: {error}"


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(_LAYOUTS), st.sampled_from(_WIRES), st.sampled_from(sorted(protocol.FIRMWARE_TABLES)),
       st.data())
def test_compiled_words_pack_and_refuse_as_the_word_by_word_reference(layout, wire, table_name, data):
    table = protocol.FIRMWARE_TABLES[table_name]
    compiled = protocol._words(layout, wire, table)
    # Also the SI values on either side of the wire's range: its ends and the 'unset' marker just beyond.
    edges = [[n / scale / units for n in (wire.largest, -wire.largest, wire.unset, wire.largest + 1)]
             for scale, units in compiled.scales]
    values = [data.draw(st.one_of(_WORD_VALUES, st.sampled_from(edge))) for edge in edges]
    names = [name or "d axis" for name, _ in layout]
    reference = _outcome(lambda: b"".join(protocol._pack(name, value, quantity, wire, table)
                                          for name, value, (_, quantity) in zip(names, values, layout, strict=True)))
    assert _outcome(lambda: compiled.pack(names, values)) == reference


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(_LAYOUTS), st.sampled_from(_WIRES), st.sampled_from(sorted(protocol.FIRMWARE_TABLES)),
       st.binary(min_size=64, max_size=64), st.booleans())
def test_compiled_words_unpack_and_refuse_as_the_word_by_word_reference(layout, wire, table_name, data, marked):
    table = protocol.FIRMWARE_TABLES[table_name]
    if marked and layout:  # the 'unset' marker in the first word, which random bytes rarely hold
        data = struct.pack("<f", math.nan) + data[4:] if wire.is_float else (
            struct.pack("<" + wire.signed, wire.unset) + data[wire.size:])
    reference = _outcome(lambda: protocol._unpack(layout, wire, data, 0, table))
    assert _outcome(lambda: protocol._words(layout, wire, table).unpack(data, 0)) == reference
