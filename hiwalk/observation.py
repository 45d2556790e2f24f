"""What the policy sees, defined once for training and deployment.

The actor frame (53 values) is built here from quantities the real robot measures: gait clock, command,
joint state of the 14 policy joints (action order), last action, and the torso IMU's gyro and orientation.
Training and deploy both call `actor_frame`, so the two cannot drift apart. The critic frame (92 values) adds
privileged simulation state; its layout lives here too so that docs, env and tests agree on one list.

Every function takes `xp`, the numpy or the torch module, and works on arrays of shape (..., n).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

ACTOR_TERMS: tuple[tuple[str, int], ...] = (
    ("phase_sin", 1), ("phase_cos", 1), ("command", 3), ("joint_pos", 14), ("joint_vel", 14),
    ("last_action", 14), ("base_ang_vel", 3), ("base_rpy", 3),
)

# Simulation-only state for the critic, appended to the noise-free actor frame.
PRIVILEGED_TERMS: tuple[tuple[str, int], ...] = (
    ("ref_joint_pos_error", 14), ("base_lin_vel", 3), ("base_height", 1), ("foot_contact", 2),
    ("stance_mask", 2), ("foot_height", 2), ("push_lin_vel", 2), ("push_ang_vel", 3), ("friction", 1),
    ("added_mass", 1), ("com_offset", 3), ("kp_scale", 1), ("kd_scale", 1), ("motor_strength", 1),
    ("joint_damping_scale", 1), ("action_latency", 1),
)
CRITIC_TERMS: tuple[tuple[str, int], ...] = ACTOR_TERMS + PRIVILEGED_TERMS

LAYOUT_FRAMES: dict[str, tuple[int, int]] = {"paper": (15, 3), "lean": (1, 1)}

# Multipliers applied before the network sees a term; a tuple scales each component of the term.
DEFAULT_SCALES: dict[str, float | tuple[float, ...]] = {
    "command": (2.0, 2.0, 0.25), "joint_pos": 1.0, "joint_vel": 0.05, "last_action": 1.0,
    "base_ang_vel": 0.25, "base_rpy": 1.0, "ref_joint_pos_error": 1.0, "base_lin_vel": 2.0,
    "base_height": 2.0, "foot_height": 10.0, "push_lin_vel": 1.0, "push_ang_vel": 1.0, "added_mass": 0.5,
    "com_offset": 20.0, "action_latency": 0.5,
}
# Uniform noise amplitude per actor term in the term's own units (rad, rad/s), training only.
DEFAULT_NOISE: dict[str, float] = {
    "joint_pos": 0.03, "joint_vel": 0.3, "base_ang_vel": 0.06, "base_rpy": 0.018,
}


class ObservationSpecError(ValueError):
    """An observation spec that cannot be used; the message names the field."""


@dataclass(frozen=True)
class ObservationSpec:
    """Layout, scaling and noise of the observations; in the ONNX metadata, so deploy rebuilds them exactly.

    `actor_frames` / `critic_frames` default to the layout's (paper: 15 and 3, lean: 1 and 1).
    """

    # The descriptions are what `hiwalk-train --list-config` prints.
    layout: str = field(default="paper", metadata={"description": "frame layout: paper or lean"})
    actor_frames: int | None = field(default=None, metadata={"description": "frames the actor sees; null: "
                                                                            "the layout's"})
    critic_frames: int | None = field(default=None, metadata={"description": "frames the critic sees; null: "
                                                                             "the layout's"})
    scales: dict[str, float | tuple[float, ...]] = field(
        default_factory=lambda: dict(DEFAULT_SCALES),
        metadata={"description": "multiplier per term (one per component for a list) before the network"})
    noise: dict[str, float] = field(
        default_factory=lambda: dict(DEFAULT_NOISE),
        metadata={"description": "uniform noise amplitude per actor term, in its own units (training only)"})

    def __post_init__(self) -> None:
        if self.layout not in LAYOUT_FRAMES:
            raise ObservationSpecError(f"observation.layout: expected one of {', '.join(LAYOUT_FRAMES)}, "
                                       f"got {self.layout!r}")
        for name, default in zip(("actor_frames", "critic_frames"), LAYOUT_FRAMES[self.layout], strict=True):
            value = getattr(self, name)
            if value is None:
                object.__setattr__(self, name, default)
            elif isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ObservationSpecError(f"observation.{name}: expected an integer >= 1, got {value!r}")
        dims = dict(CRITIC_TERMS)
        scales = {}
        for name, scale in self.scales.items():
            if name not in dims:
                raise ObservationSpecError(f"observation.scales.{name}: unknown term (expected one of "
                                           f"{', '.join(dims)})")
            scales[name] = _check_scale(name, scale, dims[name])
        object.__setattr__(self, "scales", scales)
        actor = dict(ACTOR_TERMS)
        for name, amplitude in self.noise.items():
            if name not in actor:
                raise ObservationSpecError(f"observation.noise.{name}: unknown actor term (expected one of "
                                           f"{', '.join(actor)})")
            if not _is_number(amplitude) or amplitude < 0:
                raise ObservationSpecError(f"observation.noise.{name}: expected a number >= 0, "
                                           f"got {amplitude!r}")

    @property
    def actor_frame_dim(self) -> int:
        return sum(dim for _, dim in ACTOR_TERMS)

    @property
    def critic_frame_dim(self) -> int:
        return sum(dim for _, dim in CRITIC_TERMS)

    @property
    def actor_dim(self) -> int:
        return self.actor_frame_dim * self.actor_frames  # type: ignore[operator]

    @property
    def critic_dim(self) -> int:
        return self.critic_frame_dim * self.critic_frames  # type: ignore[operator]

    def scale_vector(self, terms: tuple[tuple[str, int], ...]) -> list[float]:
        """One multiplier per value of a frame made of `terms`."""
        values: list[float] = []
        for name, dim in terms:
            scale = self.scales.get(name, 1.0)
            values.extend(scale if isinstance(scale, tuple) else (scale,) * dim)
        return values

    def noise_vector(self) -> list[float]:
        """Uniform noise amplitude per actor-frame value, in scaled units."""
        amplitudes: list[float] = []
        for name, dim in ACTOR_TERMS:
            amplitudes.extend([float(self.noise.get(name, 0.0))] * dim)
        return [a * s for a, s in zip(amplitudes, self.scale_vector(ACTOR_TERMS), strict=True)]

    def to_dict(self) -> dict[str, Any]:
        data = asdict(self)
        data["scales"] = {k: list(v) if isinstance(v, tuple) else v for k, v in self.scales.items()}
        data["actor_terms"] = [list(t) for t in ACTOR_TERMS]
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ObservationSpec:
        """Inverse of `to_dict`; refuses a spec whose actor terms differ from this code's."""
        if not isinstance(data, dict):
            raise ObservationSpecError(f"observation: expected a mapping, got {type(data).__name__}")
        terms = data.get("actor_terms")
        if terms is not None and [tuple(t) for t in terms] != list(ACTOR_TERMS):
            raise ObservationSpecError(f"observation.actor_terms: {terms} differ from this code's "
                                       f"{ACTOR_TERMS}")
        known = {"layout", "actor_frames", "critic_frames", "scales", "noise"}
        unknown = sorted(set(data) - known - {"actor_terms"})
        if unknown:
            raise ObservationSpecError(f"observation.{unknown[0]}: unknown field (expected one of "
                                       f"{', '.join(sorted(known))})")
        kwargs = {k: data[k] for k in known if k in data}
        if "scales" in kwargs:
            kwargs["scales"] = {k: tuple(v) if isinstance(v, list) else v
                                for k, v in kwargs["scales"].items()}
        return cls(**kwargs)


def _is_number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _check_scale(name: str, scale: object, dim: int) -> float | tuple[float, ...]:
    if _is_number(scale):
        return float(scale)  # type: ignore[arg-type]
    if isinstance(scale, (tuple, list)) and len(scale) == dim and all(_is_number(s) for s in scale):
        return tuple(float(s) for s in scale)
    raise ObservationSpecError(f"observation.scales.{name}: expected a number or {dim} numbers, "
                               f"got {scale!r}")


def _constant(xp: Any, values: Any, like: Any) -> Any:
    """`values` as an array with the dtype (and torch device) of `like`."""
    if xp.__name__ == "torch":
        return xp.as_tensor(values, dtype=like.dtype, device=like.device)
    return xp.asarray(values, dtype=like.dtype)


def quat_to_rpy(xp: Any, quat_wxyz: Any) -> Any:
    """Roll, pitch, yaw (intrinsic Z-Y-X) of unit quaternions (..., 4) -> (..., 3)."""
    w, x, y, z = quat_wxyz[..., 0], quat_wxyz[..., 1], quat_wxyz[..., 2], quat_wxyz[..., 3]
    roll = xp.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    sin_yaw_cos_pitch, cos_yaw_cos_pitch = 2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)
    # atan2 against cos(pitch) rather than arcsin(sin(pitch)): no clip, and accurate near +-90 degrees.
    pitch = xp.arctan2(2.0 * (w * y - z * x), xp.hypot(sin_yaw_cos_pitch, cos_yaw_cos_pitch))
    yaw = xp.arctan2(sin_yaw_cos_pitch, cos_yaw_cos_pitch)
    # concatenate, not stack: numpy's stack is Python-level, a third of the cost on one deploy frame.
    return xp.concatenate([roll[..., None], pitch[..., None], yaw[..., None]], axis=-1)


def advance_gait_phase(xp: Any, phase: Any, cycles: Any, standing: Any, standing_clock: str) -> Any:
    """The gait phase in [0, 1) `cycles` of the clock later.

    Walking, the clock runs on. Under a standing command a clock that `holds` runs on to the next double
    support, the end of the step under way (phase 0 or 0.5, both feet on the floor), and stops there, so a
    standing robot sees a constant clock and nothing drives it to step or swing; the next walking command
    restarts it from there, with the other leg than the one that stepped last. A clock that `runs` (policies
    before hiwalk-policy/4) never stops.
    """
    later = phase + cycles
    if standing_clock == "runs":
        return later % 1.0
    step = xp.floor(2.0 * phase)  # 0: the right leg's half of the cycle, 1: the left's
    at_boundary = 2.0 * phase == step
    crossed = xp.floor(2.0 * later) > step
    held = xp.where(at_boundary, phase, ((step + 1.0) / 2.0) % 1.0)
    return xp.where(standing & (at_boundary | crossed), held, later % 1.0)


def actor_frame(xp: Any, spec: ObservationSpec, *, phase: Any, command: Any, joint_pos_rel: Any,
                joint_vel: Any, last_action: Any, base_ang_vel: Any, base_quat: Any) -> Any:
    """One scaled, noise-free actor frame (..., 53).

    Joint values in action order; `base_ang_vel` (gyro) and `base_quat` (w, x, y, z) from the IMU.
    """
    angle = 2.0 * math.pi * _constant(xp, phase, command)
    raw = xp.concatenate([
        xp.sin(angle)[..., None], xp.cos(angle)[..., None], command, joint_pos_rel, joint_vel, last_action,
        base_ang_vel, quat_to_rpy(xp, base_quat),
    ], axis=-1)
    if raw.shape[-1] != spec.actor_frame_dim:
        raise ObservationSpecError(f"actor frame: expected {spec.actor_frame_dim} values, "
                                   f"got {raw.shape[-1]} (terms {ACTOR_TERMS})")
    return raw * _constant(xp, spec.scale_vector(ACTOR_TERMS), raw)


def critic_frame(xp: Any, spec: ObservationSpec, clean_actor_frame: Any, **privileged: Any) -> Any:
    """The critic frame (..., 92): the noise-free actor frame, then each of PRIVILEGED_TERMS, scaled."""
    missing = [name for name, _ in PRIVILEGED_TERMS if name not in privileged]
    extra = sorted(set(privileged) - {name for name, _ in PRIVILEGED_TERMS})
    if missing or extra:
        raise ObservationSpecError(f"critic frame: missing terms {missing}, unknown terms {extra}")
    parts = [privileged[name] for name, _ in PRIVILEGED_TERMS]
    for (name, dim), part in zip(PRIVILEGED_TERMS, parts, strict=True):
        if part.shape[-1] != dim:
            raise ObservationSpecError(f"critic frame: term {name} has {part.shape[-1]} values, "
                                       f"expected {dim}")
    extra_frame = xp.concatenate(parts, axis=-1)
    extra_frame = extra_frame * _constant(xp, spec.scale_vector(PRIVILEGED_TERMS), extra_frame)
    return xp.concatenate([clean_actor_frame, extra_frame], axis=-1)


class FrameStack:
    """A history of frames per environment (N, frames, dim), read flat (N, frames * dim), oldest first."""

    def __init__(self, xp: Any, num_envs: int, frames: int, dim: int, like: Any = None) -> None:
        self._xp = xp
        self.frames, self.dim = frames, dim
        shape = (num_envs, frames, dim)
        if like is None:
            self._buffer = xp.zeros(shape, dtype=xp.float32)
        elif xp.__name__ == "torch":
            self._buffer = xp.zeros(shape, dtype=like.dtype, device=like.device)
        else:
            self._buffer = xp.zeros(shape, dtype=like.dtype)

    @property
    def flat(self) -> Any:
        return self._buffer.reshape(self._buffer.shape[0], self.frames * self.dim)

    def push(self, frame: Any) -> Any:
        """Append the newest frame (N, dim), dropping the oldest; return the flat history."""
        self._buffer = self._xp.concatenate([self._buffer[:, 1:], frame[:, None]], axis=1)
        return self.flat

    def reset(self, env_ids_or_mask: Any, frame: Any) -> None:
        """Fill the whole history of the selected environments with `frame`, (n_selected, dim) or (dim,)."""
        self._buffer[env_ids_or_mask] = frame[..., None, :]
