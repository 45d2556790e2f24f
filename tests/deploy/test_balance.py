"""The ankle balance of the PD-held states: its law, where it acts, and what it does to the mock robot."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from hiwalk.deploy.balance import AnkleBalance, ankle_offsets
from hiwalk.deploy.cycle_record import STATES
from hiwalk.deploy.loop import LoopConfig
from hiwalk.deploy.session import Session
from hiwalk.deploy.state_machine import State
from hiwalk.deploy.telemetry import read_cycles
from hiwalk.observation import quat_to_rpy
from hiwalk.robot import StanceBalance
from hiwalk.shipped import DEFAULT_POLICY

from .conftest import ROBOT, quick_options

CONFIG = StanceBalance(k_angle=0.5, k_rate=0.02, max_offset_rad=0.15)
UPRIGHT = np.array([1.0, 0.0, 0.0, 0.0])


def about(axis: int, angle: float) -> np.ndarray:
    """The quaternion (w, x, y, z) of a rotation by `angle` about body axis `axis` (0: x, 1: y)."""
    q = np.array([math.cos(angle / 2), 0.0, 0.0, 0.0])
    q[1 + axis] = math.sin(angle / 2)
    return q


def test_an_upright_still_base_leaves_the_ankles_alone():
    assert ankle_offsets(UPRIGHT, np.zeros(3), CONFIG) == (0.0, 0.0)


def test_the_ankles_lean_into_pitch_and_its_rate():
    pitch, roll = ankle_offsets(about(1, -0.1), np.array([0.0, -0.5, 0.0]), CONFIG)
    assert pitch == pytest.approx(0.5 * -0.1 + 0.02 * -0.5)
    assert roll == pytest.approx(0.0, abs=1e-12)


def test_the_ankles_lean_into_roll_and_its_rate():
    pitch, roll = ankle_offsets(about(0, 0.08), np.array([0.3, 0.0, 2.0]), CONFIG)  # yaw rate: no part in it
    assert roll == pytest.approx(0.5 * 0.08 + 0.02 * 0.3)
    assert pitch == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_an_offset_never_passes_its_limit(sign):
    pitch, roll = ankle_offsets(about(1, sign * 0.6), np.array([sign * 10.0, sign * 10.0, 0.0]), CONFIG)
    assert pitch == sign * CONFIG.max_offset_rad and roll == sign * CONFIG.max_offset_rad


def test_only_the_ankle_joints_of_the_description_move():
    balance = AnkleBalance(ROBOT, CONFIG)
    target = ROBOT.array("default_position")
    balanced = balance.apply(target, about(1, 0.1), np.zeros(3))
    moved = {name for name, before, after in zip(ROBOT.joint_names, target, balanced, strict=True)
             if before != after}
    assert moved == {ankle.pitch for ankle in ROBOT.parallel_ankles}
    np.testing.assert_allclose(balanced[balance.pitch] - target[balance.pitch], 0.05)
    np.testing.assert_array_equal(target, ROBOT.array("default_position"))  # the caller's target is left as it was


def walk_and_sit(tmp_path, balance: bool) -> dict[str, np.ndarray]:
    """A lockstep session with the shipped policy: 2 s walking, then the end; its cycle rows."""
    options = quick_options(DEFAULT_POLICY, tmp_path / str(balance), command="0.3,0,0",
                            loop=replace(LoopConfig(ramp_min_s=0.6, damp_hold_s=0.06), balance=balance,
                                         duration_s=6.0))
    session = Session(options)
    try:
        session.open()
        session.connect()
        while session.loop.step():
            pass
    finally:
        session.close("finished", None)
    return read_cycles(session.folder)


@pytest.fixture(scope="module")
def with_and_without(tmp_path_factory):
    folder = tmp_path_factory.mktemp("balance")
    return walk_and_sit(folder, True), walk_and_sit(folder, False)


def rows_in(cycles: dict[str, np.ndarray], state: State) -> np.ndarray:
    return cycles["state"] == STATES.index(state)


def test_the_ramp_from_passive_is_not_balanced_and_standing_is(with_and_without):
    balanced, plain = with_and_without
    ramp = rows_in(plain, State.RAMP) & (np.cumsum(rows_in(plain, State.STAND)) == 0)  # the first ramp only
    np.testing.assert_array_equal(balanced["target"][ramp], plain["target"][ramp])  # lockstep: the same run
    stand = rows_in(balanced, State.STAND)
    offsets = balanced["target"][stand] - ROBOT.array("default_position")
    ankles = AnkleBalance(ROBOT, ROBOT.stance_balance).pitch
    assert np.abs(offsets[:, ankles]).max() > 1e-3
    expected = [ankle_offsets(q, g, ROBOT.stance_balance)[0] for q, g in
                zip(balanced["imu_quaternion"][stand], balanced["imu_gyro"][stand], strict=True)]
    np.testing.assert_allclose(offsets[:, ankles[0]], expected, atol=1e-6)


def test_balance_keeps_the_sitting_robot_nearer_upright(with_and_without):
    """Handed over from walking, the PD hold alone sways the robot back (9 deg with v1 in lockstep); the
    balanced one stays within 5 deg."""
    worst = []
    for cycles in with_and_without:
        sitting = rows_in(cycles, State.SIT) | rows_in(cycles, State.REST)
        assert sitting.any() and not rows_in(cycles, State.DAMP)[:np.flatnonzero(sitting)[-1]].any()
        pitch = quat_to_rpy(np, cycles["imu_quaternion"][sitting].astype(float))[:, 1]
        worst.append(np.degrees(np.abs(pitch).max()))
    balanced, plain = worst
    assert balanced < 5.0 and balanced < 0.7 * plain, worst
