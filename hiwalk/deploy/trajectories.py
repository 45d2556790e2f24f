"""The held joints' paths in time: a minimum-jerk ramp between two poses, and the sit-down made of two of them."""

from __future__ import annotations

import numpy as np

SIT_BACK_MIN_S = 0.5  # the first part of the sit-down: in double support the policy's targets are near default


class Ramp:
    """Minimum-jerk move from `start` to `goal` (model order): at least `min_s`, and long enough that no
    joint moves faster than `speed_rad_s`."""

    def __init__(self, start: np.ndarray, goal: np.ndarray, began: float, min_s: float, speed_rad_s: float
                 ) -> None:
        self.start, self.goal, self.began = start, goal, began
        distance = float(np.max(np.abs(goal - start)))
        # Minimum jerk peaks at 1.875 x the mean speed.
        self.duration = max(min_s, 1.875 * distance / speed_rad_s)

    def at(self, now: float) -> np.ndarray:
        s = min(max((now - self.began) / self.duration, 0.0), 1.0)
        blend = s**3 * (10.0 - 15.0 * s + 6.0 * s * s)
        return self.start + (self.goal - self.start) * blend

    def done(self, now: float) -> bool:
        return now - self.began >= self.duration


class SitDown:
    """From `start` back to the default pose (as fast as a ramp may), a stand there, then the slow move to the
    rest pose; one path in time, like Ramp."""

    def __init__(self, start: np.ndarray, default: np.ndarray, rest: np.ndarray, began: float, *,
                 back_speed_rad_s: float, stand_s: float, min_s: float, speed_rad_s: float) -> None:
        self.back = Ramp(start, default, began, SIT_BACK_MIN_S, back_speed_rad_s)
        self.down = Ramp(default, rest, began + self.back.duration + stand_s, min_s, speed_rad_s)

    def at(self, now: float) -> np.ndarray:
        return self.back.at(now) if now < self.down.began else self.down.at(now)

    def done(self, now: float) -> bool:
        return self.down.done(now)
