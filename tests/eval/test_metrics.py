"""The metric functions against synthetic trajectories with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from hiwalk.eval.metrics import (
    arm_leg_correlation,
    fall_rate,
    gait_symmetry_index,
    swing_amplitude_deg,
    symmetry_index,
    tracking_error,
)

DT = 0.02
T = np.arange(0, 10, DT)
STEPS_PER_CYCLE = 20
PHASE = 2 * np.pi * np.arange(T.size) / STEPS_PER_CYCLE


def test_arm_in_phase_with_the_opposite_thigh_correlates_one():
    hip = np.stack([0.3 * np.sin(PHASE), 0.3 * np.sin(PHASE + np.pi)], axis=1)
    # The left arm moves with the right hip, the right arm with the left hip.
    shoulder = np.stack([0.2 * np.sin(PHASE + np.pi), 0.2 * np.sin(PHASE)], axis=1)
    r_left, r_right = arm_leg_correlation(shoulder, hip)
    assert r_left == pytest.approx(1.0)
    assert r_right == pytest.approx(1.0)


def test_arm_with_the_same_side_thigh_correlates_minus_one():
    hip = np.stack([0.3 * np.sin(PHASE), 0.3 * np.sin(PHASE + np.pi)], axis=1)
    r_left, r_right = arm_leg_correlation(hip.copy(), hip)
    assert r_left == pytest.approx(-1.0)
    assert r_right == pytest.approx(-1.0)


def test_still_arms_have_no_correlation():
    hip = np.stack([np.sin(PHASE), -np.sin(PHASE)], axis=1)
    assert arm_leg_correlation(np.zeros_like(hip), hip) == (0.0, 0.0)


def test_a_robot_that_falls_is_counted_as_fallen():
    assert fall_rate(np.array([False, True, False, False])) == 0.25
    assert fall_rate(np.zeros(100, dtype=bool)) == 0.0


def test_tracking_error_ignores_settling_and_invalid_samples():
    commanded = np.full(T.size, 0.4)
    actual = np.where(T < 1.0, 0.0, 0.45)  # slow start, then 0.05 m/s too fast
    assert tracking_error(actual, commanded, DT, settle_s=1.0) == pytest.approx(0.05)
    valid = T < 5.0
    actual_fallen = np.where(T < 5.0, actual, 9.0)
    assert tracking_error(actual_fallen, commanded, DT, valid=valid) == pytest.approx(0.05)


def test_swing_amplitude_is_peak_to_peak_in_degrees():
    assert swing_amplitude_deg(np.radians(15) * np.sin(PHASE)) == pytest.approx(30.0, rel=0.01)


def test_symmetry_index():
    assert symmetry_index(10.0, 10.0) == 0.0
    assert symmetry_index(11.0, 9.0) == pytest.approx(20.0)


def test_a_limping_gait_is_asymmetric():
    hip = np.stack([0.3 * np.sin(PHASE), 0.15 * np.sin(PHASE + np.pi)], axis=1)
    left_stance = np.arange(T.size) % STEPS_PER_CYCLE < STEPS_PER_CYCLE // 2
    contact = np.stack([left_stance, ~left_stance], axis=1)
    assert gait_symmetry_index(hip, contact) == pytest.approx(100 * 0.15 / 0.225, rel=0.02)
    symmetric = np.stack([hip[:, 0], -hip[:, 0]], axis=1)
    assert gait_symmetry_index(symmetric, contact) < 2.0
