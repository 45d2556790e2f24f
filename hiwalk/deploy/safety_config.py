"""The safety layer's settings and the range each must stay in, apart from the layer itself (which loads
Pinocchio), so that hiwalk-deploy's command line offers them without loading it."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class SafetyConfig:
    soft_margin_rad: float = 0.05  # targets stay this far inside the URDF position limits
    max_tilt_rad: float = 0.6  # base z axis vs world z (34 deg): the robot is falling
    # A motor may go without a good reading, or without a command sent to it, for its command timeout less
    # this: one period, so DAMP goes out before the motor's own watchdog fires.
    timeout_margin_s: float = 0.020
    max_imu_age_s: float = 0.030
    max_temperature_c: float = 70.0
    max_bad_readings: int = 4  # implausible replies in a row from one motor (two per cycle): a broken sensor
    max_effort_ratio: float = 1.5  # measured-state torque estimate over this x the effort limit

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            low, high = SAFE_RANGES[name]
            if not (math.isfinite(value) and low <= value <= high):
                raise ValueError(f"safety.{name}: expected a number in [{low:g}, {high:g}], got {value!r}")


# Each SafetyConfig field's safe range: outside it a rule is switched off in effect (a tilt no fall reaches, IMU
# data older than a step, a motor past its rated temperature) or trips an upright robot.
SAFE_RANGES: dict[str, tuple[float, float]] = {
    "soft_margin_rad": (0.0, 0.2),
    "max_tilt_rad": (0.05, 1.0),  # 57 degrees: later than this the robot is on its way to the floor
    "timeout_margin_s": (0.0, 0.1),
    "max_imu_age_s": (0.005, 0.1),
    "max_temperature_c": (20.0, 90.0),
    "max_bad_readings": (1, 20),
    "max_effort_ratio": (1.0, 3.0),
}
