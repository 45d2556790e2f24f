"""Inside one cycle: the step sums of a joint's position and velocity as the motor's PD, stepped every physics_dt
h, makes them between two rows' logged states.

Between rows k and k+1 (N steps of h) each joint obeys, as the firmware and the mock step it (the PD law on the
step's starting state, the joint's damping implicit, semi-implicit Euler):

    I (v_i+1 - v_i) / h = gain (kp (p*_i - p_i) - kd v_i) - damping v_i+1 + e0 + e1 i / N
    p_i+1 = p_i + h v_i+1

with I = M_jj + armature, p*_i the step's mean delayed target, and e0 + e1 i / N everything else (gravity, the
other joints and the base, friction) as a ramp over the cycle: the two numbers that make the steps end on row
k+1's state. The sums S_p = h sum p_i and S_v = h sum v_i (i < N) are what the PD's impulse over the cycle needs;
a cubic between the rows misses them for a joint as light and stiff as a swinging ankle (sqrt(kp / I) T = 1.6).
"""

from __future__ import annotations

import numpy as np


def _stepped(p: np.ndarray, v: np.ndarray, targets: np.ndarray | None, ramp: tuple[float, float], steps: int,
             inertia: np.ndarray, gain: float, kp: np.ndarray, kd: np.ndarray, damping: float, h: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """End position and velocity, S_p and S_v, each (k, j), from (p, v) over `steps` steps under `targets`
    (k, steps, j; None: zero) and the ramp e0 + e1 i / steps."""
    p_sum, v_sum = np.zeros_like(p), np.zeros_like(p)
    for i in range(steps):
        p_sum += p
        v_sum += v
        target = targets[:, i] if targets is not None else 0.0
        force = gain * (kp * (target - p) - kd * v) + ramp[0] + ramp[1] * (i / steps)
        v = (v + h * force / inertia) / (1.0 + h * damping / inertia)
        p = p + h * v
    return p, v, p_sum * h, v_sum * h


def step_sums(start: tuple[np.ndarray, np.ndarray], end: tuple[np.ndarray, np.ndarray], targets: np.ndarray,
              inertia: np.ndarray, gain: float, kp: np.ndarray, kd: np.ndarray, damping: float, h: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
    """(S_p, S_v), each (k, j): the step sums of the cycles from `start` to `end` (positions, velocities; (k, j))
    under the per-step targets (k, N, j); h (k, 1) each cycle's step."""
    steps, zeros = targets.shape[1], np.zeros_like(start[0])
    args = (steps, inertia, gain, kp, kd, damping, h)
    p, v, p_sum, v_sum = _stepped(*start, targets, (0.0, 0.0), *args)
    # the steps are linear in (e0, e1): the ramp's two responses from rest, without targets
    (p0, v0, sp0, sv0), (p1, v1, sp1, sv1) = (_stepped(zeros, zeros, None, ramp, *args)
                                              for ramp in ((1.0, 0.0), (0.0, 1.0)))
    miss_p, miss_v = end[0] - p, end[1] - v
    determinant = p0 * v1 - p1 * v0
    e0 = (miss_p * v1 - p1 * miss_v) / determinant
    e1 = (p0 * miss_v - miss_p * v0) / determinant
    return p_sum + e0 * sp0 + e1 * sp1, v_sum + e0 * sv0 + e1 * sv1
