"""Excitation for system identification (`hiwalk-deploy --excite`): the robot hung, every joint moved around the
default pose by a known signal instead of the policy, through the safety layer like every other command.

The session runs as a walking one (PASSIVE, RAMP, STAND, then the signal in place of the policy; at its end the
robot comes to rest as usual) and records the run folder as usual: hiwalk-sysid fits the motors to its targets
and measured states. Two signals, per joint group (robot.yaml's joints by side and limb, below):

- multisine: each joint a sum of sines on its own frequencies (log-spaced over the band, dealt out across the
  joints, so that no two joints share one and their responses separate), random phases; all joints at once.
- chirp: a sine swept from `low_hz` to `high_hz`, the groups one after another (a group's joints alternate in
  sign), the others held at the default pose.

Each joint's peak offset is `amplitude_rad`, less where its position limits leave less room (80 % of it, inside
the safety layer's soft margin); the signal is scaled down where its speed would exceed `max_speed_rad_s`, and
faded in and out over `fade_s` so that it starts and ends at rest at the default pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from hiwalk.deploy.command_names import EXCITATION_S, SIGNALS
from hiwalk.deploy.commands import CommandSource
from hiwalk.deploy.safety import SafetyConfig
from hiwalk.hal.bus import JointState
from hiwalk.hal.imu_frames import ImuSample
from hiwalk.robot import Robot

_ROOM_SHARE = 0.8  # of the room between the default pose and the soft limits
_GRID_POINTS = 4096  # samples per excitation over which the peaks are measured
_SINES_PER_JOINT = 8
_HEADROOM = 0.95  # the peaks are measured on a grid: a true peak between its points is a little higher


@dataclass(frozen=True)
class ExcitationConfig:
    signal: Literal["multisine", "chirp"] = "multisine"
    duration_s: float = EXCITATION_S
    amplitude_rad: float = 0.15  # peak offset from the default pose, each joint
    max_speed_rad_s: float = 2.0  # peak target speed, each joint
    low_hz: float = 0.2
    high_hz: float = 4.0
    fade_s: float = 1.0
    seed: int = 0  # the multisine's phases

    def __post_init__(self) -> None:
        if self.signal not in SIGNALS:
            raise ValueError(f"excitation signal {self.signal!r}: expected one of {', '.join(SIGNALS)}")
        for name in ("duration_s", "amplitude_rad", "max_speed_rad_s", "low_hz", "high_hz"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"excitation {name}: expected a finite number > 0, got {value!r}")
        if not self.low_hz < self.high_hz:
            raise ValueError(f"excitation band: low_hz {self.low_hz:g} must be below high_hz {self.high_hz:g}")
        if not 0 <= 2 * self.fade_s < self.duration_s:
            raise ValueError(f"excitation fade_s {self.fade_s:g}: expected >= 0 and under half the duration")


def joint_groups(robot: Robot) -> dict[str, list[int]]:
    """Joints (model order indices) by limb: left leg, right leg, waist, left arm, right arm."""
    legs = {"hip", "knee", "ankle"}
    groups: dict[str, list[int]] = {}
    for i, name in enumerate(robot.joint_names):
        side, _, part = name.partition("_")
        limb = "leg" if part.split("_")[0] in legs else "arm"
        group = f"{side}_{limb}" if side in ("l", "r") else name.split("_")[0]
        groups.setdefault(group, []).append(i)
    return groups


def joint_room(robot: Robot, margin_rad: float = SafetyConfig.soft_margin_rad) -> np.ndarray:
    """How far each joint may move either way from its default pose inside the soft limits."""
    default = robot.array("default_position")
    limits = np.array([j.position_limits for j in robot.joints], dtype=float)
    return np.maximum(np.minimum(default - limits[:, 0], limits[:, 1] - default) - margin_rad, 0.0)


class Excitation:
    """The offsets from the default pose (model order) at `t` seconds into the excitation; zero outside it."""

    def __init__(self, robot: Robot, config: ExcitationConfig) -> None:
        self.config = config
        n = len(robot.joints)
        self.groups = joint_groups(robot)
        if config.signal == "multisine":
            self._frequencies, self._phases = self._multisine_plan(n)
        peak = np.minimum(config.amplitude_rad, _ROOM_SHARE * joint_room(robot))
        grid = np.linspace(0.0, config.duration_s, _GRID_POINTS)
        raw = np.stack([self._raw(t) for t in grid])
        speed = np.abs(np.diff(raw, axis=0)).max(axis=0) / (grid[1] - grid[0])
        height = np.abs(raw).max(axis=0)
        with np.errstate(divide="ignore", invalid="ignore"):
            self.scale = _HEADROOM * np.nan_to_num(np.minimum(peak / height, config.max_speed_rad_s / speed))

    def _multisine_plan(self, n: int) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """Log-spaced frequencies across the band, dealt out across the joints (each about eight)."""
        config = self.config
        chosen = np.geomspace(config.low_hz, config.high_hz, _SINES_PER_JOINT * n)
        rng = np.random.default_rng(config.seed)
        frequencies = [chosen[j::n] for j in range(n)]
        return frequencies, [rng.uniform(0, 2 * np.pi, len(f)) for f in frequencies]

    def _raw(self, t: float) -> np.ndarray:
        config = self.config
        n = sum(len(g) for g in self.groups.values())
        if config.signal == "multisine":
            # equal speed per component: amplitudes fall as 1 / f
            return np.array([np.sum(np.sin(2 * np.pi * f * t + p) / f) for f, p in
                             zip(self._frequencies, self._phases, strict=True)])
        out = np.zeros(n)
        slot = config.duration_s / len(self.groups)
        k = min(int(t // slot), len(self.groups) - 1)
        tau = t - k * slot
        rate = (config.high_hz - config.low_hz) / slot
        value = math.sin(2 * math.pi * (config.low_hz * tau + 0.5 * rate * tau * tau)) * _fade(tau, slot,
                                                                                              config.fade_s)
        members = list(self.groups.values())[k]
        out[members] = value * np.where(np.arange(len(members)) % 2 == 0, 1.0, -1.0)
        return out

    def offsets(self, t: float) -> np.ndarray:
        config = self.config
        if not 0.0 <= t <= config.duration_s:
            return np.zeros_like(self.scale)
        return self.scale * self._raw(t) * _fade(t, config.duration_s, config.fade_s)


def _fade(t: float, length: float, fade: float) -> float:
    """A raised cosine up over the first `fade` seconds and down over the last."""
    if fade <= 0:
        return 1.0
    edge = min(t, length - t) / fade
    return 0.5 - 0.5 * math.cos(math.pi * min(max(edge, 0.0), 1.0))


class ExcitationDriver:
    """Takes the policy's place in the deploy loop (the interface PolicyDriver gives it): every joint's target is
    the default pose plus the excitation's offset at the time since walking began."""

    standing_clock = "holds"  # the loop's hand-over test: the excitation has no gait, it may stop at any time

    def __init__(self, robot: Robot, config: ExcitationConfig) -> None:
        self.excitation = Excitation(robot, config)
        self.index = np.arange(len(robot.joints))
        self.default = robot.array("default_position")
        self.phase = 0.0
        self.last_action = np.zeros(len(robot.joints))
        self._started: float | None = None

    def reset(self) -> None:
        self._started, self.last_action = None, np.zeros_like(self.last_action)

    def observe(self, now: float, command: np.ndarray, state: JointState, imu: ImuSample) -> np.ndarray:
        """The excitation's clock: seconds since the first cycle after `reset`."""
        if self._started is None:
            self._started = now
        return np.array([now - self._started])

    def bound_command(self, wanted: np.ndarray) -> np.ndarray:
        return np.zeros(3)

    def warm(self) -> None:
        """Nothing to bring into the caches."""

    def act(self, observation: np.ndarray) -> np.ndarray:
        return self.excitation.offsets(float(observation[0]))

    def targets(self, action: np.ndarray) -> np.ndarray:
        self.last_action = np.asarray(action, dtype=float)
        return self.default + self.last_action


class ExcitationCommand(CommandSource):
    """No velocity command; the session comes to rest once the excitation is over."""

    def __init__(self, duration_s: float) -> None:
        self.duration_s = duration_s

    def command(self, walk_time_s: float) -> np.ndarray:
        return np.zeros(3)

    def finished(self, walk_time_s: float) -> bool:
        return walk_time_s >= self.duration_s
