"""What the grid, standing and coordination trials score: the whole command space, standing still, the walk's
feet and motors. Pure functions over a `Rollout` (hiwalk.eval.rollout) and the metrics in hiwalk.eval.metrics.

The grid holds steady commands at the edges and middles of the trained ranges: each axis alone (its edges, half
edges and middle, each unless zero), forward with each edge of the turn and of the
sideways range at half the top forward speed, and the top forward speed with half of each. A zero command is
not a grid point: standing is the standing trial's.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from hiwalk.eval.metrics import (
    cost_of_transport,
    cycle_mean,
    double_support_share,
    drift_speed,
    foot_clearance,
    foot_slip,
    mechanical_power,
    start_time,
    stop_time,
    swing_amplitude_deg,
)

if TYPE_CHECKING:
    from hiwalk.eval.rollout import Rollout

AXES = ("vx", "vy", "yaw_rate")


def _axis_points(low: float, high: float) -> list[float]:
    """Edges, half edges toward zero and the middle of [low, high], zero left out, in order."""
    candidates = [low, high, 0.5 * (low + high), 0.5 * low if low < 0 else 0.0, 0.5 * high if high > 0 else 0.0]
    return sorted({round(v, 9) for v in candidates if abs(v) > 1e-9})


def grid_points(ranges: dict[str, Sequence[float]]) -> np.ndarray:
    """(P, 3) steady commands (vx, vy, wz) over the trained ranges `lin_vel_x`, `lin_vel_y`, `ang_vel_z`."""
    (x_lo, x_hi), (y_lo, y_hi), (w_lo, w_hi) = (ranges[k] for k in ("lin_vel_x", "lin_vel_y", "ang_vel_z"))
    points = [(v, 0.0, 0.0) for v in _axis_points(x_lo, x_hi)]
    points += [(0.0, v, 0.0) for v in _axis_points(y_lo, y_hi)]
    points += [(0.0, 0.0, v) for v in _axis_points(w_lo, w_hi)]
    if x_hi > 0:
        for forward, share in ((0.5 * x_hi, 1.0), (x_hi, 0.5)):
            points += [(forward, 0.0, share * w) for w in (w_lo, w_hi) if abs(w) > 1e-9]
            points += [(forward, share * y, 0.0) for y in (y_lo, y_hi) if abs(y) > 1e-9]
    unique = dict.fromkeys(tuple(round(c, 9) for c in point) for point in points)
    return np.array(list(unique), dtype=float).reshape(-1, 3)


def grid_tracking(data: Rollout, points: np.ndarray, settle_steps: int) -> tuple[dict[str, float], list[dict]]:
    """Robot i held point i // (N / P). Per point and axis, the achieved velocity is the mean over its live
    robots' samples after `settle_steps` (whole gait cycles, but for the last partial one), the error its
    distance from the command; the metrics are each axis's worst error (NaN when a point lost every robot)
    and the grid's fall rate. Also the table, one row per point."""
    per_point = data.valid.shape[1] // len(points)
    mask = data.valid[settle_steps:].reshape(-1, len(points), per_point)
    counts = mask.sum(axis=(0, 2))
    achieved = np.full((len(points), 3), math.nan)
    for axis, values in enumerate((data.vx, data.vy, data.yaw_rate)):
        samples = values[settle_steps:].reshape(-1, len(points), per_point)
        achieved[counts > 0, axis] = (samples * mask).sum(axis=(0, 2))[counts > 0] / counts[counts > 0]
    errors = np.abs(achieved - points)
    falls = data.fell.reshape(len(points), per_point).sum(axis=1)
    rows = [{"command": point.tolist(), "achieved": _plain(value), "error": _plain(error), "robots": per_point,
             "falls": int(fell)} for point, value, error, fell in zip(points, achieved, errors, falls, strict=True)]
    metrics = {f"grid_{axis}_error": float(np.max(errors[:, i])) for i, axis in enumerate(AXES)}
    metrics["grid_fall_rate"] = float(data.fell.mean())
    return metrics, rows


def standing_metrics(data: Rollout, stop_step: int, restart_step: int, walk_speed: float, within_steps: int,
                     cycle_steps: int) -> tuple[dict[str, float], dict[str, Any]]:
    """The zero command arrives before step `stop_step`, the walk command (walk_speed, 0, 0) again before
    `restart_step`. Over the robots that never fell: seconds to the last step after the stop (`stop_s`); after
    `within_steps` more, until the restart, the share of time with both feet down, the base's drift speed and
    the arms' swing (the larger shoulder's P98 - P2); seconds from the restart until the gait-cycle mean
    forward speed reaches half the command (`start_s`). Each is the mean over those robots (NaN: none)."""
    dt, standers = data.dt, np.flatnonzero(~data.fell)
    names = ("stop_s", "stand_double_support", "stand_drift_speed", "stand_arm_swing_deg", "start_s")
    if standers.size == 0:
        return dict.fromkeys(names, math.nan), {"robots": 0}
    stand, still = slice(stop_step, restart_step), slice(stop_step + within_steps, restart_step)
    restart_vx = cycle_mean(data.vx[restart_step:], cycle_steps)
    per_robot = {name: [] for name in names}
    for i in standers:
        per_robot["stop_s"].append(stop_time(data.foot_contact[stand, i], dt))
        per_robot["stand_double_support"].append(double_support_share(data.foot_contact[still, i]))
        per_robot["stand_drift_speed"].append(drift_speed(data.base_xy[still, i], dt))
        per_robot["stand_arm_swing_deg"].append(max(swing_amplitude_deg(data.shoulder_pitch[still, i, side])
                                                    for side in (0, 1)))
        per_robot["start_s"].append(start_time(restart_vx[:, i], walk_speed, dt))
    metrics = {name: float(np.mean(values)) for name, values in per_robot.items()}
    return metrics, {"robots": int(standers.size), "worst": {name: _worst(name, values)
                                                             for name, values in per_robot.items()}}


def effort_metrics(data: Rollout, rows: np.ndarray, robots: np.ndarray, limits: dict[str, np.ndarray],
                   masses: np.ndarray, actuators: Sequence[str]) -> tuple[dict[str, float], dict[str, Any]]:
    """Reported without floors, over the time rows `rows` of the robots `robots` (a steady walk): foot
    clearance (m) and slip in contact (m/s), means over feet and robots; the highest peak torque and joint speed
    as a share of the joint's limit (`limits` effort and velocity, per actuator; the joint in the details);
    mechanical power (W) and cost of transport (`masses`: each robot's, kg), means over the robots."""
    names = ("foot_clearance_m", "foot_slip_m_s", "peak_torque_ratio", "peak_joint_speed_ratio",
             "mechanical_power_w", "cost_of_transport")
    if robots.size == 0 or rows.size < 2:
        return dict.fromkeys(names, math.nan), {}
    dt = data.dt
    contact = data.foot_contact[rows][:, robots]
    clearance = [foot_clearance(data.foot_height[rows, i, f], data.foot_contact[rows, i, f])
                 for i in robots for f in (0, 1)]
    slip = [foot_slip(data.foot_xy[rows, i, f], data.foot_contact[rows, i, f], dt) for i in robots for f in (0, 1)]
    torque_peak = np.abs(data.torque[rows][:, robots]).max(axis=(0, 1)) / limits["effort"]
    speed_peak = np.abs(data.joint_speed[rows][:, robots]).max(axis=(0, 1)) / limits["velocity"]
    power = mechanical_power(data.torque[rows][:, robots], data.joint_speed[rows][:, robots]).mean(axis=0)
    speed = data.vx[rows][:, robots].mean(axis=0)
    cot = [cost_of_transport(p, m, v) for p, m, v in zip(power, masses[robots], speed, strict=True)]
    metrics = {"foot_clearance_m": _nanmean(clearance), "foot_slip_m_s": _nanmean(slip),
               "peak_torque_ratio": float(torque_peak.max()), "peak_joint_speed_ratio": float(speed_peak.max()),
               "mechanical_power_w": float(power.mean()), "cost_of_transport": _nanmean(cot)}
    details = {"peak_torque_joint": actuators[int(torque_peak.argmax())],
               "peak_joint_speed_joint": actuators[int(speed_peak.argmax())],
               "double_support_share": float(contact.all(axis=-1).mean()), "walking_speed_m_s": float(speed.mean())}
    return metrics, details


def _nanmean(values: Sequence[float]) -> float:
    finite = [v for v in values if math.isfinite(v)]
    return float(np.mean(finite)) if finite else math.nan


def _worst(name: str, values: list[float]) -> float | None:
    """The worst robot's value: the lowest share of double support, the highest of the others (NaN first)."""
    array = np.asarray(values, dtype=float)
    if np.isnan(array).any():
        return None
    return float(array.min() if name == "stand_double_support" else array.max())


def _plain(values: np.ndarray) -> list[float | None]:
    return [None if math.isnan(v) else float(v) for v in values]
