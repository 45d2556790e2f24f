"""Gait and robustness metrics over recorded trajectories: pure numpy functions, time along axis 0.

The same functions score simulated evaluation episodes and deploy run folders, so a policy is judged by one
definition wherever it ran. Sign convention (robot.yaml axes): shoulder and hip pitch both rotate about +y,
so a negative angle swings the arm or the thigh forward; "arm forward with the opposite leg" is a positive
correlation of each shoulder's pitch with the opposite hip's pitch.
"""

from __future__ import annotations

import numpy as np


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
