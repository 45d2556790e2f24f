"""Gait and robustness metrics over recorded trajectories: pure numpy functions, time along axis 0.

The same functions score simulated evaluation episodes and deploy run folders, so a policy is judged by one
definition wherever it ran. Sign convention (robot.yaml axes): shoulder and hip pitch both rotate about +y,
so a negative angle swings the arm or the thigh forward; "arm forward with the opposite leg" is a positive
correlation of each shoulder's pitch with the opposite hip's pitch.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from hiwalk.eval.rollout import Rollout

TRACKING_SETTLE_S = 1.0   # tracking is scored this long after the start and after each command change


def fall_rate(fell: np.ndarray) -> float:
    """Share of episodes that ended by a fall: mean(fell)."""
    fell = np.asarray(fell, dtype=bool)
    if fell.size == 0:
        raise ValueError("fall_rate: no episodes")
    return float(fell.mean())


def tracking_error(actual: np.ndarray, commanded: np.ndarray, dt: float, settle_s: float = 1.0,
                   valid: np.ndarray | None = None) -> float:
    """Mean absolute tracking error after settling: mean_{t >= settle, valid} |actual_t - commanded_t|.

    `actual`, `commanded` and `valid` are (T,) or (T, N); `valid` masks out samples after a fall or a reset.
    """
    actual, commanded = np.asarray(actual, dtype=float), np.asarray(commanded, dtype=float)
    if actual.shape != commanded.shape:
        raise ValueError(f"tracking_error: actual {actual.shape} and commanded {commanded.shape} differ")
    start = round(settle_s / dt)
    error = np.abs(actual - commanded)[start:]
    mask = np.ones_like(error, dtype=bool) if valid is None else np.asarray(valid, dtype=bool)[start:]
    if not mask.any():
        raise ValueError("tracking_error: no valid samples after settling")
    return float(error[mask].mean())


def cycle_mean(signal: np.ndarray, window: int) -> np.ndarray:
    """(T, N) -> (T, N): the mean over the last `window` samples (fewer at the start).

    A command asks for a velocity of the walk, not of each instant of a step: the pelvis sways in yaw and
    surges in x within every step, so tracking compares the command with the velocity over one gait cycle.
    """
    total = np.cumsum(signal, axis=0)
    shifted = np.zeros_like(total)
    shifted[window:] = total[:-window]
    count = np.minimum(np.arange(1, signal.shape[0] + 1), window)[:, None]
    return (total - shifted) / count


def correlation(a: np.ndarray, b: np.ndarray) -> float:
    """Pearson correlation r = cov(a, b) / (std(a) std(b)); 0 when either signal does not move."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    a, b = a - a.mean(), b - b.mean()
    denominator = np.sqrt((a * a).sum() * (b * b).sum())
    return float((a * b).sum() / denominator) if denominator > 1e-12 else 0.0


def arm_leg_correlation(shoulder_pitch: np.ndarray, hip_pitch: np.ndarray) -> tuple[float, float]:
    """(r_L, r_R): each shoulder's pitch against the opposite hip's pitch; columns are (left, right).

    r_L = corr(shoulder_L, hip_R), r_R = corr(shoulder_R, hip_L). +1 is the human pattern: the arm swings
    forward with the opposite leg.
    """
    shoulder_pitch, hip_pitch = np.asarray(shoulder_pitch), np.asarray(hip_pitch)
    left = correlation(shoulder_pitch[:, 0], hip_pitch[:, 1])
    return left, correlation(shoulder_pitch[:, 1], hip_pitch[:, 0])


def swing_amplitude_deg(angle: np.ndarray) -> float:
    """Peak-to-peak swing in degrees, robust to outliers: P98(angle) - P2(angle)."""
    low, high = np.percentile(np.asarray(angle, dtype=float), [2.0, 98.0])
    return float(np.degrees(high - low))


def symmetry_index(left: float, right: float) -> float:
    """Robinson's gait symmetry index in percent: SI = 100 |X_L - X_R| / (0.5 (X_L + X_R))."""
    mean = 0.5 * (abs(left) + abs(right))
    return float(100.0 * abs(left - right) / mean) if mean > 1e-12 else 0.0


def stance_share(contact: np.ndarray) -> float:
    """Share of samples in which a foot is on the ground: mean(contact)."""
    return float(np.asarray(contact, dtype=bool).mean())


def gait_symmetry_index(hip_pitch: np.ndarray, foot_contact: np.ndarray) -> float:
    """The worse of two left/right symmetry indices: hip pitch swing amplitude and stance share."""
    hip_pitch, foot_contact = np.asarray(hip_pitch), np.asarray(foot_contact)
    amplitude = symmetry_index(swing_amplitude_deg(hip_pitch[:, 0]), swing_amplitude_deg(hip_pitch[:, 1]))
    stance = symmetry_index(stance_share(foot_contact[:, 0]), stance_share(foot_contact[:, 1]))
    return max(amplitude, stance)


# ---------------------------------------------------------------- standing still and starting again

def lift_offs(contact: np.ndarray) -> np.ndarray:
    """(T, feet) bool -> (T,) bool: a foot left the ground at this sample (in contact at the one before)."""
    contact = np.asarray(contact, dtype=bool)
    lifted = np.zeros(contact.shape[0], dtype=bool)
    lifted[1:] = (contact[:-1] & ~contact[1:]).any(axis=-1)
    return lifted


def stop_time(contact: np.ndarray, dt: float) -> float:
    """Seconds from the first sample (the stop command) to the last lift-off of either foot: how long the robot
    went on stepping; 0 when no foot left the ground. Samples one step apart, (T, feet) bool."""
    lifted = np.flatnonzero(lift_offs(contact))
    return float(lifted[-1] * dt) if lifted.size else 0.0


def double_support_share(contact: np.ndarray) -> float:
    """Share of samples with every foot on the ground, (T, feet) bool."""
    return float(np.asarray(contact, dtype=bool).all(axis=-1).mean())


def drift_speed(position_xy: np.ndarray, dt: float) -> float:
    """Mean horizontal speed of a standing base: |p_end - p_start| / duration, (T, 2) in m."""
    position_xy = np.asarray(position_xy, dtype=float)
    return float(np.linalg.norm(position_xy[-1] - position_xy[0]) / (dt * (len(position_xy) - 1)))


def start_time(velocity: np.ndarray, commanded: float, dt: float) -> float:
    """Seconds from the first sample (a new command) until the (gait-cycle mean) velocity has reached half the
    command, in its direction; NaN when it never does. `velocity` (T,)."""
    reached = np.flatnonzero(np.asarray(velocity, dtype=float) * np.sign(commanded) >= 0.5 * abs(commanded))
    return float(reached[0] * dt) if reached.size else float("nan")


# ---------------------------------------------------------------- how the walk treats the feet and motors

def foot_clearance(height: np.ndarray, contact: np.ndarray) -> float:
    """Mean over every swing (a stretch out of contact that starts and ends within the record) of the foot's
    highest point above the floor in it, in m; NaN without a whole swing. (T,) each, one foot."""
    height, contact = np.asarray(height, dtype=float), np.asarray(contact, dtype=bool)
    edges = np.diff(contact.astype(np.int8))
    starts, ends = np.flatnonzero(edges == -1) + 1, np.flatnonzero(edges == 1) + 1
    ends = ends[ends > starts[0]] if starts.size else ends[:0]
    peaks = [height[s:e].max() for s, e in zip(starts, ends, strict=False)]
    return float(np.mean(peaks)) if peaks else float("nan")


def foot_slip(position_xy: np.ndarray, contact: np.ndarray, dt: float) -> float:
    """Mean horizontal speed of a foot over the steps it is on the ground at both ends of, in m/s; NaN when
    it never is. `position_xy` (T, 2), `contact` (T,)."""
    position_xy, contact = np.asarray(position_xy, dtype=float), np.asarray(contact, dtype=bool)
    planted = contact[1:] & contact[:-1]
    if not planted.any():
        return float("nan")
    speed = np.linalg.norm(np.diff(position_xy, axis=0), axis=-1) / dt
    return float(speed[planted].mean())


def mechanical_power(torque: np.ndarray, joint_speed: np.ndarray) -> np.ndarray:
    """(T, joints) each -> (T,): sum over the joints of |tau * omega| in W (a motor spends energy braking too)."""
    return np.abs(np.asarray(torque, dtype=float) * np.asarray(joint_speed, dtype=float)).sum(axis=-1)


def cost_of_transport(power_w: float, mass_kg: float, speed_m_s: float) -> float:
    """Dimensionless P / (m g v); NaN when the robot does not move."""
    return float(power_w / (mass_kg * 9.81 * abs(speed_m_s))) if abs(speed_m_s) > 1e-6 else float("nan")


# ----------------------------------------------------------------------------------------------------------
# over a rollout or a run: settling, tracking and the gait

def steps_since_change(signal: np.ndarray) -> np.ndarray:
    """(T, N, ...) -> (T, N): policy steps since the signal last changed (0 at the first sample and at each
    change; NaN counts as a change, so a NaN stretch restarts the count when it ends)."""
    changed = np.ones(signal.shape[:2], dtype=bool)
    difference = signal[1:] != signal[:-1]
    changed[1:] = difference.reshape(*difference.shape[:2], -1).any(-1)
    index = np.where(changed, np.arange(signal.shape[0])[:, None], 0)
    return np.arange(signal.shape[0])[:, None] - np.maximum.accumulate(index, axis=0)


def tracking_mask(valid: np.ndarray, command: np.ndarray, dt: float) -> np.ndarray:
    """Samples scored for tracking: valid, and at least TRACKING_SETTLE_S after the start and each command
    change."""
    settle = round(TRACKING_SETTLE_S / dt)
    since_start = np.arange(1, valid.shape[0] + 1)[:, None]
    return valid & (since_start >= settle) & (steps_since_change(command) >= settle)


def mean_tracking_error(actual: np.ndarray, commanded: np.ndarray, dt: float, mask: np.ndarray) -> float:
    """The mean absolute error over the samples of `mask`; NaN when there are none."""
    if not mask.any():
        return math.nan
    return tracking_error(actual, commanded, dt, settle_s=0.0, valid=mask)


def tracking_metrics(data: Rollout, cycle_time: float) -> dict[str, float]:
    """Mean absolute error of the gait-cycle mean velocity. The settling time (TRACKING_SETTLE_S) is longer
    than a cycle, so every scored window lies within one command and before any fall."""
    mask = tracking_mask(data.valid, data.command, data.dt)
    window = steps_of(cycle_time, data.dt)
    return {"vx_tracking_error": mean_tracking_error(cycle_mean(data.vx, window), data.command[..., 0],
                                                     data.dt, mask),
            "yaw_rate_tracking_error": mean_tracking_error(cycle_mean(data.yaw_rate, window),
                                                           data.command[..., 2], data.dt, mask)}


GAIT_METRICS = ("arm_leg_correlation_left", "arm_leg_correlation_right", "swing_amplitude_deg_left",
                "swing_amplitude_deg_right")


def gait_metrics(shoulder_pitch: np.ndarray, hip_pitch: np.ndarray, foot_contact: np.ndarray | None) -> \
        dict[str, float]:
    """Coordination of one walk, (T, 2) each (left, right); without foot contact the symmetry index is the hip
    swing's alone (`hip_swing_symmetry_index`)."""
    r_left, r_right = arm_leg_correlation(shoulder_pitch, hip_pitch)
    metrics = dict(zip(GAIT_METRICS, (r_left, r_right, swing_amplitude_deg(shoulder_pitch[:, 0]),
                                      swing_amplitude_deg(shoulder_pitch[:, 1])), strict=True))
    if foot_contact is None:
        metrics["hip_swing_symmetry_index"] = symmetry_index(swing_amplitude_deg(hip_pitch[:, 0]),
                                                             swing_amplitude_deg(hip_pitch[:, 1]))
    else:
        metrics["gait_symmetry_index"] = gait_symmetry_index(hip_pitch, foot_contact)
    return metrics


def gait_metrics_over(data: Rollout, rows: np.ndarray, robots: np.ndarray, min_samples: int) -> dict[str, float]:
    """Gait metrics of each robot in `robots` over the time rows `rows`, averaged over the robots; NaN when
    there are none or fewer than `min_samples` rows."""
    names = (*GAIT_METRICS, "gait_symmetry_index")
    if robots.size == 0 or rows.size < min_samples:
        return dict.fromkeys(names, math.nan)
    per_robot = [gait_metrics(data.shoulder_pitch[rows, i], data.hip_pitch[rows, i], data.foot_contact[rows, i])
                 for i in robots]
    return {name: float(np.mean([m[name] for m in per_robot])) for name in names}


def steps_of(seconds: float, dt: float) -> int:
    """Whole policy steps of `dt` in `seconds`, at least one."""
    return max(1, round(seconds / dt))
