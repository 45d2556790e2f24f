"""The command grid, the standing trial and the walk's feet and motors, scored on synthetic rollouts with known
answers: a robot that under-tracks vy fails the vy floor, one that steps in place at a zero command fails
standing, and so on."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hiwalk.eval.command_space import effort_metrics, grid_points, grid_tracking, standing_metrics
from hiwalk.eval.metrics import (
    cost_of_transport,
    double_support_share,
    drift_speed,
    foot_clearance,
    foot_slip,
    mechanical_power,
    start_time,
    stop_time,
)
from hiwalk.eval.rollout import Rollout
from hiwalk.eval.trials import FLOORS, EvalReport

DT, CYCLE = 0.02, 0.5
CYCLE_STEPS = round(CYCLE / DT)
RANGES = {"lin_vel_x": [-0.4, 0.8], "lin_vel_y": [-0.3, 0.3], "ang_vel_z": [-0.8, 0.8]}


def synthetic(command: np.ndarray, vx: np.ndarray, vy: np.ndarray, yaw_rate: np.ndarray,
              contact: np.ndarray | None = None, **fields: np.ndarray) -> Rollout:
    steps, robots = vx.shape
    return Rollout(dt=DT, valid=np.ones((steps, robots), bool), fell=np.zeros(robots, bool), command=command,
                   vx=vx, vy=vy, yaw_rate=yaw_rate, shoulder_pitch=fields.pop("shoulder_pitch",
                                                                              np.zeros((steps, robots, 2))),
                   hip_pitch=np.zeros((steps, robots, 2)),
                   foot_contact=np.ones((steps, robots, 2), bool) if contact is None else contact, qpos=None,
                   **fields)


def tracking_robots(points: np.ndarray, vy_gain: float = 1.0, steps: int = 500) -> Rollout:
    """One robot per grid point: it walks the command with a sway of +-0.3 within every step, vy scaled by
    `vy_gain` (1: perfect)."""
    sway = 0.3 * np.sin(2 * np.pi * DT * np.arange(steps) / CYCLE)[:, None]
    command = np.broadcast_to(points, (steps, *points.shape)).copy()
    return synthetic(command, points[:, 0] + sway, vy_gain * points[:, 1] + sway, points[:, 2] + sway)


def test_the_grid_covers_each_axis_alone_and_forward_with_turn_and_sideways():
    points = grid_points(RANGES)
    as_set = {tuple(p) for p in points.tolist()}
    assert {(-0.4, 0, 0), (-0.2, 0, 0), (0.2, 0, 0), (0.4, 0, 0), (0.8, 0, 0)} <= as_set   # edges, middles
    assert {(0, -0.3, 0), (0, 0.3, 0), (0, 0, -0.8), (0, 0, 0.8)} <= as_set
    assert {(0.4, 0, -0.8), (0.4, 0, 0.8), (0.8, 0, 0.4), (0.4, 0.3, 0), (0.8, -0.15, 0)} <= as_set
    assert (0, 0, 0) not in as_set and len(as_set) == len(points)        # standing is not a grid point


def test_a_robot_that_tracks_every_point_passes_the_grid_floors():
    points = grid_points(RANGES)
    metrics, rows = grid_tracking(tracking_robots(points), points, settle_steps=100)
    for axis in ("vx", "vy", "yaw_rate"):
        assert metrics[f"grid_{axis}_error"] < 0.01      # the sway within a step averages out
    assert len(rows) == len(points) and rows[0]["command"] == points[0].tolist()


def test_a_robot_that_under_tracks_vy_fails_the_vy_floor_alone():
    points = grid_points(RANGES)
    metrics, rows = grid_tracking(tracking_robots(points, vy_gain=0.45), points, settle_steps=100)
    assert metrics["grid_vy_error"] == pytest.approx(0.55 * 0.3, abs=0.01)   # the sideways edge: 0.135 short
    assert metrics["grid_vy_error"] > FLOORS["grid_vy_error"][1]
    assert metrics["grid_vx_error"] < FLOORS["grid_vx_error"][1]
    assert metrics["grid_yaw_rate_error"] < FLOORS["grid_yaw_rate_error"][1]
    worst = max(rows, key=lambda row: row["error"][1])
    assert abs(worst["command"][1]) == 0.3 and worst["achieved"][1] == pytest.approx(0.45 * worst["command"][1],
                                                                                   abs=0.01)


def test_a_grid_point_that_lost_every_robot_fails():
    points = grid_points(RANGES)
    data = tracking_robots(points)
    data.valid[50:, 3] = False
    data.fell[3] = True
    metrics, rows = grid_tracking(data, points, settle_steps=100)
    assert math.isnan(metrics["grid_vx_error"]) and rows[3]["achieved"] == [None, None, None]
    assert metrics["grid_fall_rate"] == pytest.approx(1 / len(points))
    report = EvalReport("synthetic", metrics)
    assert not report.passed


# ---------------------------------------------------------------------------------------------- standing

STOP, RESTART, END = 150, 350, 500       # walk 3 s, stand 4 s, walk 3 s


def standing_robot(keeps_stepping: bool = False, swings_arms: bool = False, drifts: float = 0.0,
                   starts_after_s: float = 0.3) -> Rollout:
    """One robot walking at 0.4 m/s with alternating steps, told to stop at STOP and to walk again at RESTART.
    It stops stepping 0.5 s after the stop unless it `keeps_stepping`; standing, the base drifts at `drifts`
    m/s; it reaches the walk speed `starts_after_s` after the restart."""
    t = np.arange(END)
    stepping = (t < STOP + 25) | (t >= RESTART) | keeps_stepping
    swing_phase = (t // (CYCLE_STEPS // 2)) % 2            # which foot swings this half cycle
    contact = np.ones((END, 1, 2), bool)
    in_air = stepping & ((t % (CYCLE_STEPS // 2)) < 8)
    contact[in_air & (swing_phase == 0), 0, 0] = False
    contact[in_air & (swing_phase == 1), 0, 1] = False
    walking = (t < STOP) | (t >= RESTART + round(starts_after_s / DT))
    vx = np.where(walking, 0.4, 0.0)[:, None]
    command = np.zeros((END, 1, 3))
    command[(t < STOP) | (t >= RESTART), 0, 0] = 0.4
    base_x = np.cumsum(vx[:, 0] * DT) + np.where((t >= STOP) & (t < RESTART), drifts * DT * (t - STOP), 0.0)
    base_xy = np.stack([base_x, np.zeros(END)], axis=-1)[:, None]
    swing = 0.3 * np.sin(2 * np.pi * DT * t / CYCLE) * (stepping | swings_arms)
    shoulder = np.stack([swing, -swing], axis=-1)[:, None]
    return synthetic(command, vx, np.zeros_like(vx), np.zeros_like(vx), contact, base_xy=base_xy,
                     shoulder_pitch=shoulder)


def score_standing(data: Rollout) -> dict[str, float]:
    metrics, _ = standing_metrics(data, STOP, RESTART, 0.4, within_steps=50, cycle_steps=CYCLE_STEPS)
    return metrics


def passes(metrics: dict[str, float]) -> dict[str, bool]:
    return {name: EvalReport("synthetic", {name: value}).passed for name, value in metrics.items()}


def test_a_robot_that_stops_stands_still_and_starts_again_passes_standing():
    metrics = score_standing(standing_robot())
    half_cycle = CYCLE_STEPS // 2                 # a foot lifts at the start of every half cycle
    last_lift = (STOP + 25 - 1) // half_cycle * half_cycle
    assert metrics["stop_s"] == pytest.approx((last_lift - STOP) * DT)
    assert metrics["stand_double_support"] == 1.0
    assert metrics["stand_drift_speed"] == pytest.approx(0.0, abs=1e-9)
    assert metrics["stand_arm_swing_deg"] == pytest.approx(0.0, abs=1e-9)
    assert metrics["start_s"] == pytest.approx(0.3 + 0.5 * CYCLE, abs=0.05)   # the cycle mean lags half a cycle
    assert all(passes(metrics).values())


def test_a_robot_that_steps_in_place_at_a_zero_command_fails_standing():
    verdicts = passes(score_standing(standing_robot(keeps_stepping=True)))
    assert not verdicts["stop_s"] and not verdicts["stand_double_support"] and not verdicts["stand_arm_swing_deg"]
    assert verdicts["stand_drift_speed"] and verdicts["start_s"]


def test_swinging_arms_drifting_and_a_slow_start_each_fail_their_own_floor():
    assert passes(score_standing(standing_robot(swings_arms=True))) == {
        "stop_s": True, "stand_double_support": True, "stand_drift_speed": True, "stand_arm_swing_deg": False,
        "start_s": True}
    drifting = score_standing(standing_robot(drifts=0.1))
    assert drifting["stand_drift_speed"] == pytest.approx(0.1, rel=0.02)
    assert not passes(drifting)["stand_drift_speed"]
    slow = score_standing(standing_robot(starts_after_s=1.5))
    assert not passes(slow)["start_s"]
    never = standing_robot(starts_after_s=10.0)
    assert math.isnan(score_standing(never)["start_s"])


def test_standing_metric_functions():
    contact = np.ones((100, 2), bool)
    assert stop_time(contact, DT) == 0.0 and double_support_share(contact) == 1.0
    contact[40:45, 1] = False                  # one last step, lifted at sample 40
    assert stop_time(contact, DT) == pytest.approx(0.8)
    assert double_support_share(contact) == pytest.approx(0.95)
    assert drift_speed(np.array([[0.0, 0.0], [0.03, 0.04]]), 1.0) == pytest.approx(0.05)
    assert start_time(np.array([0.0, 0.1, 0.25, 0.4]), 0.4, DT) == pytest.approx(2 * DT)
    assert start_time(np.array([0.0, -0.1, -0.3]), -0.4, DT) == pytest.approx(2 * DT)   # backward


# ---------------------------------------------------------------------------------------------- feet, motors

def test_foot_clearance_is_the_mean_highest_point_of_each_whole_swing():
    height = np.zeros(60)
    contact = np.ones(60, bool)
    for start, peak in ((0, 0.09), (20, 0.04), (40, 0.06)):   # the first swing began before the record
        contact[start:start + 8] = False
        height[start:start + 8] = peak * np.sin(np.pi * np.arange(1, 9) / 9)
    contact[:1] = False
    expected = np.mean([height[20:28].max(), height[40:48].max()])
    assert foot_clearance(height, contact) == pytest.approx(expected)
    assert math.isnan(foot_clearance(np.zeros(10), np.ones(10, bool)))


def test_foot_slip_is_the_speed_of_a_planted_foot():
    xy = np.stack([0.01 * np.arange(20), np.zeros(20)], axis=-1)        # 0.5 m/s at 0.02 s
    contact = np.ones(20, bool)
    assert foot_slip(xy, contact, DT) == pytest.approx(0.5)
    contact[5:15] = False                                                 # in the air: not slip
    xy[5:15, 0] += 1.0
    assert foot_slip(xy, contact, DT) == pytest.approx(0.5)
    assert math.isnan(foot_slip(xy, np.zeros(20, bool), DT))


def test_power_and_cost_of_transport():
    torque, speed = np.array([[2.0, -3.0]]), np.array([[1.5, 2.0]])      # 3 W driving, 6 W braking
    assert mechanical_power(torque, speed)[0] == pytest.approx(9.0)
    assert cost_of_transport(98.1, 10.0, 0.5) == pytest.approx(2.0)
    assert math.isnan(cost_of_transport(10.0, 10.0, 0.0))


def test_effort_metrics_name_the_joint_nearest_its_limits():
    steps, robots = 50, 2
    torque = np.ones((steps, robots, 3))
    torque[10, 1, 2] = -12.0                                             # 12 of 24 Nm on the third joint
    joint_speed = np.full((steps, robots, 3), 2.0)
    joint_speed[20, 0, 0] = 15.0                                         # 15 of 20 rad/s on the first
    contact = np.ones((steps, robots, 2), bool)
    data = synthetic(np.zeros((steps, robots, 3)), np.full((steps, robots), 0.5), np.zeros((steps, robots)),
                     np.zeros((steps, robots)), contact, foot_height=np.zeros((steps, robots, 2)),
                     foot_xy=np.zeros((steps, robots, 2, 2)), torque=torque, joint_speed=joint_speed)
    limits = {"effort": np.array([24.0, 24.0, 24.0]), "velocity": np.array([20.0, 20.0, 20.0])}
    metrics, details = effort_metrics(data, np.arange(steps), np.arange(robots), limits, np.array([10.0, 10.0]),
                                      ["a", "b", "c"])
    assert metrics["peak_torque_ratio"] == pytest.approx(0.5) and details["peak_torque_joint"] == "c"
    assert metrics["peak_joint_speed_ratio"] == pytest.approx(0.75) and details["peak_joint_speed_joint"] == "a"
    assert metrics["foot_slip_m_s"] == 0.0 and math.isnan(metrics["foot_clearance_m"])   # never lifted
    assert metrics["cost_of_transport"] == pytest.approx(metrics["mechanical_power_w"] / (10.0 * 9.81 * 0.5),
                                                         rel=0.05)
