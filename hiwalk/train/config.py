"""The whole training configuration: one dataclass table per concern, presets, validation and CLI overrides.

    cfg = preset("default")                                  # or preset("paper"): Table II of the paper
    cfg = apply_overrides(cfg, ["env.num_envs=256", "randomization.friction=[0.5, 1.0]"])

Every value is checked when a config is built; a bad one raises `ConfigError` with one line naming the field,
e.g. "env.num_envs: expected an integer >= 1, got 0". Values given on the command line are read as YAML.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import types
import typing
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

import yaml

from hiwalk.observation import ObservationSpec, ObservationSpecError
from hiwalk.robot import Robot
from hiwalk.train.rewards_config import RewardsConfig, RewardsConfigError

Check = Callable[[Any], "str | None"]
ARCHS = ("lstm", "gru", "mlp", "cnn1d")  # the network families hiwalk.train.models builds


class ConfigError(ValueError):
    """A training setting that cannot be used; the message is one line naming the field."""


def _is_number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def integer(lo: int) -> Check:
    def check(value: Any) -> str | None:
        if type(value) is int and value >= lo:
            return None
        return f"expected an integer >= {lo}, got {value!r}"
    return check


def number(lo: float | None = None, hi: float | None = None, positive: bool = False) -> Check:
    def check(value: Any) -> str | None:
        if not _is_number(value):
            return f"expected a finite number, got {value!r}"
        if positive and value <= 0:
            return f"expected a number > 0, got {value!r}"
        if lo is not None and value < lo:
            return f"expected a number >= {lo}, got {value!r}"
        if hi is not None and value > hi:
            return f"expected a number <= {hi}, got {value!r}"
        return None
    return check


def optional(inner: Check) -> Check:
    return lambda value: None if value is None else inner(value)


def interval(lo: float | None = None) -> Check:
    """A [low, high] pair with low <= high, both >= lo."""
    def check(value: Any) -> str | None:
        if not (isinstance(value, tuple) and len(value) == 2 and all(_is_number(v) for v in value)):
            return f"expected [low, high], got {value!r}"
        low, high = value
        if low > high:
            return f"expected low <= high, got [{low}, {high}]"
        if lo is not None and low < lo:
            return f"expected values >= {lo}, got [{low}, {high}]"
        return None
    return check


def choice(*options: str) -> Check:
    return lambda value: None if value in options else f"expected one of {', '.join(options)}, got {value!r}"


def flag(value: Any) -> str | None:
    return None if isinstance(value, bool) else f"expected true or false, got {value!r}"


def names(count: int | None = None) -> Check:
    def check(value: Any) -> str | None:
        if isinstance(value, tuple) and all(isinstance(v, str) and v for v in value) \
                and (count is None or len(value) == count):
            return None
        return f"expected a list of {count or 'some'} names, got {value!r}"
    return check


def text(value: Any) -> str | None:
    return None if isinstance(value, str) and value else f"expected a non-empty string, got {value!r}"


def numbers(count: int) -> Check:
    def check(value: Any) -> str | None:
        if isinstance(value, tuple) and len(value) == count and all(_is_number(v) for v in value):
            return None
        return f"expected {count} numbers, got {value!r}"
    return check


def integer_interval(lo: int) -> Check:
    def check(value: Any) -> str | None:
        if isinstance(value, tuple) and not all(type(v) is int for v in value):
            return f"expected two integers, got {value!r}"
        return interval(lo)(value)
    return check


def positive_integers(value: Any) -> str | None:
    if isinstance(value, tuple) and value and all(integer(1)(v) is None for v in value):
        return None
    return f"expected a list of integers >= 1, got {value!r}"


def _field(default: Any, check: Check) -> Any:
    return field(default=default, metadata={"check": check})


class _Table:
    """A config table whose fields carry their checks; built tables are always valid."""

    SECTION: ClassVar[str]

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            problem = f.metadata["check"](getattr(self, f.name))
            if problem:
                raise ConfigError(f"{self.SECTION}.{f.name}: {problem}")


@dataclass
class EnvConfig(_Table):
    SECTION = "env"

    num_envs: int = _field(512, integer(1))
    episode_length_s: float = _field(20.0, number(positive=True))
    policy_rate_hz: float | None = _field(None, optional(number(positive=True)))     # None: robot.yaml's
    physics_timestep: float | None = _field(None, optional(number(positive=True)))   # None: robot.yaml's
    action_scale: float = _field(0.25, number(positive=True))   # target = default + scale * clip(action)
    action_clip: float = _field(10.0, number(positive=True))
    backend: str = _field("mujoco_batch", choice("mujoco_batch", "warp"))   # warp: MuJoCo Warp, hiwalk[gpu]
    num_threads: int = _field(0, integer(0))                    # physics threads; 0: every core
    fall_height: float = _field(0.3, number(positive=True))     # m, pelvis height that ends an episode
    fall_tilt: float = _field(1.0, number(positive=True, hi=math.pi))   # rad, base tilt that ends an episode
    contact_force: float = _field(5.0, number(positive=True))   # N, normal force of a foot in contact


@dataclass
class GaitConfig(_Table):
    """Humanoid-Gym's phase clock and sine reference; the left leg swings in the second half of each cycle."""

    SECTION = "gait"

    cycle_time: float = _field(0.5, number(positive=True))      # s
    swing_amplitude: float = _field(0.15, number(lo=0.0))       # rad of hip pitch at mid-swing
    left_leg: tuple[str, ...] = _field(("l_hip_pitch", "l_knee", "l_ankle_pitch"), names(3))
    right_leg: tuple[str, ...] = _field(("r_hip_pitch", "r_knee", "r_ankle_pitch"), names(3))
    # Offset of hip, knee and ankle pitch per unit of swing_amplitude; the signs follow the Hi's joint axes
    # (negative hip pitch swings the thigh forward, positive knee flexes).
    swing_gains: tuple[float, ...] = _field((-1.0, 2.0, -1.0), numbers(3))
    arms: tuple[str, ...] = _field(("l_shoulder_pitch", "r_shoulder_pitch"), names(2))
    arm_amplitude: float = _field(0.25, number(lo=0.0))         # rad; each arm follows the opposite hip
    double_support: float = _field(0.1, number(lo=0.0, hi=1.0))  # |sin| below this: both feet in stance


@dataclass
class CommandConfig(_Table):
    SECTION = "commands"

    lin_vel_x: tuple[float, float] = _field((-0.4, 0.8), interval())   # m/s, base frame
    lin_vel_y: tuple[float, float] = _field((-0.3, 0.3), interval())   # m/s
    ang_vel_z: tuple[float, float] = _field((-0.8, 0.8), interval())   # rad/s
    resample_interval_s: float = _field(5.0, number(positive=True))
    standing_fraction: float = _field(0.2, number(lo=0.0, hi=1.0))      # share of zero (standing) commands


@dataclass
class RandomizationConfig(_Table):
    """Per-environment ranges, sampled uniformly at every reset; pushes also on their interval.

    A range [x, x] fixes the value; `enabled: false` gives every environment the nominal robot (hi.xml as it is:
    constant torque limits, no torsional friction), no pushes, no latency, no initial-state noise and no
    observation noise (for evaluation). Where each default range comes from: docs/training.md.
    """

    SECTION = "randomization"

    enabled: bool = _field(True, flag)
    friction: tuple[float, float] = _field((0.3, 1.5), interval(0.0))             # sliding, every geom
    link_mass_scale: tuple[float, float] = _field((0.9, 1.1), interval(0.01))     # each link, independently
    added_base_mass: tuple[float, float] = _field((-0.5, 1.5), interval())        # kg on the base link
    base_com_offset: tuple[float, float] = _field((-0.02, 0.02), interval())      # m, each axis
    kp_scale: tuple[float, float] = _field((0.85, 1.15), interval(0.0))
    kd_scale: tuple[float, float] = _field((0.85, 1.15), interval(0.0))
    motor_strength: tuple[float, float] = _field((0.85, 1.15), interval(0.01))    # torque limit scale
    joint_damping_scale: tuple[float, float] = _field((0.8, 1.2), interval(0.0))
    joint_armature_scale: tuple[float, float] = _field((0.5, 1.5), interval(0.0))  # each motor model
    joint_frictionloss: tuple[float, float] = _field((0.0, 0.05), interval(0.0))  # Nm, every joint
    encoder_bias: tuple[float, float] = _field((-0.02, 0.02), interval())         # rad, each joint
    action_latency_physics_steps: tuple[int, int] = _field((0, 4), integer_interval(0))  # 0-20 ms at 5 ms
    no_load_speed_scale: tuple[float, float] = _field((0.8, 1.2), interval(0.01))  # each motor model
    contact_timeconst: tuple[float, float] = _field((0.01, 0.04), interval(0.001))  # s, solref[0], every geom
    contact_dampratio: tuple[float, float] = _field((1.0, 2.0), interval(0.01))     # solref[1], every geom
    torsional_friction: tuple[float, float] = _field((0.005, 0.2), interval(0.0))  # m, the feet (condim 4)
    push_interval_s: float = _field(5.0, number(positive=True))
    push_lin_vel: float = _field(0.5, number(lo=0.0))        # m/s, max xy kick of the base
    push_ang_vel: float = _field(0.4, number(lo=0.0))        # rad/s, max kick about each base axis
    init_joint_pos: float = _field(0.1, number(lo=0.0))      # rad, around the default pose
    init_joint_vel: float = _field(0.1, number(lo=0.0))      # rad/s
    init_base_lin_vel: float = _field(0.1, number(lo=0.0))   # m/s, each axis
    init_base_ang_vel: float = _field(0.1, number(lo=0.0))   # rad/s, each axis
    init_base_yaw: float = _field(math.pi, number(lo=0.0, hi=math.pi))   # rad, heading drawn in [-this, this]


@dataclass
class AlgorithmConfig(_Table):
    """rsl-rl PPO arguments, by their rsl-rl names."""

    SECTION = "algorithm"

    num_learning_epochs: int = _field(5, integer(1))
    num_mini_batches: int = _field(4, integer(1))
    clip_param: float = _field(0.2, number(positive=True))
    gamma: float = _field(0.994, number(lo=0.0, hi=1.0))
    lam: float = _field(0.95, number(lo=0.0, hi=1.0))
    value_loss_coef: float = _field(1.0, number(lo=0.0))
    entropy_coef: float = _field(0.001, number(lo=0.0))
    learning_rate: float = _field(1e-3, number(positive=True))
    max_grad_norm: float = _field(1.0, number(positive=True))
    use_clipped_value_loss: bool = _field(True, flag)
    schedule: str = _field("adaptive", choice("adaptive", "fixed"))
    desired_kl: float = _field(0.01, number(positive=True))


@dataclass
class ModelConfig(_Table):
    """Arguments of hiwalk.train.models, by their names there."""

    SECTION = "model"

    arch: str = _field("lstm", choice(*ARCHS))
    rnn_hidden_dim: int = _field(128, integer(1))
    actor_hidden_dims: tuple[int, ...] = _field((256, 128), positive_integers)
    critic_hidden_dims: tuple[int, ...] = _field((256, 256, 128), positive_integers)
    critic_temporal: bool = _field(True, flag)
    conv_channels: tuple[int, ...] = _field((32, 32), positive_integers)
    kernel_size: int = _field(3, integer(1))
    activation: str = _field("elu", choice("elu", "relu", "tanh", "selu", "lrelu", "sigmoid", "identity"))
    init_noise_std: float = _field(1.0, number(positive=True))
    obs_normalization: bool = _field(True, flag)


@dataclass
class RunnerConfig(_Table):
    SECTION = "runner"

    num_steps_per_env: int = _field(24, integer(1))
    max_iterations: int = _field(1500, integer(1))
    save_interval: int = _field(50, integer(1))
    experiment_name: str = _field("hiwalk", text)
    logger: str = _field("tensorboard", choice("tensorboard", "csv"))
    device: str = _field("cpu", lambda v: None if isinstance(v, str) and (v == "cpu" or v.startswith("cuda"))
                         else f"expected cpu or cuda[:N], got {v!r}")
    seed: int = _field(0, integer(0))


@dataclass
class TrainConfig:
    env: EnvConfig = field(default_factory=EnvConfig)
    gait: GaitConfig = field(default_factory=GaitConfig)
    commands: CommandConfig = field(default_factory=CommandConfig)
    randomization: RandomizationConfig = field(default_factory=RandomizationConfig)
    observation: ObservationSpec = field(default_factory=ObservationSpec)
    rewards: RewardsConfig = field(default_factory=RewardsConfig)
    algorithm: AlgorithmConfig = field(default_factory=AlgorithmConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    runner: RunnerConfig = field(default_factory=RunnerConfig)

    def validate(self) -> None:
        """Check every table again, e.g. after fields were edited in place."""
        for f in dataclasses.fields(self):
            table = getattr(self, f.name)
            expected = typing.get_type_hints(TrainConfig)[f.name]
            if not isinstance(table, expected):
                raise ConfigError(f"{f.name}: expected a {expected.__name__}, got {type(table).__name__}")
            if isinstance(table, ObservationSpec):
                _rebuild(ObservationSpec, _plain(table), f.name)
            else:
                try:
                    table.validate()
                except RewardsConfigError as exc:
                    raise ConfigError(str(exc)) from None

    def to_dict(self) -> dict[str, Any]:
        """Plain nested dicts and lists, for logs, checkpoints and ONNX metadata."""
        return _plain(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        """Build from nested dicts (as `to_dict` gives or YAML holds); missing keys keep their defaults."""
        if not isinstance(data, dict):
            raise ConfigError(f"config: expected a mapping of sections, got {type(data).__name__}")
        hints = typing.get_type_hints(cls)
        _refuse_unknown(data, hints, "")
        return cls(**{name: _rebuild(hints[name], value, name) for name, value in data.items()})


@dataclass(frozen=True)
class ControlTiming:
    policy_rate_hz: float
    physics_timestep: float
    decimation: int          # physics steps per policy step

    @property
    def policy_dt(self) -> float:
        return 1.0 / self.policy_rate_hz


def control_timing(env: EnvConfig, robot: Robot) -> ControlTiming:
    """The policy rate and physics timestep in force: the config's, else robot.yaml's."""
    rate = env.policy_rate_hz or robot.policy_rate_hz
    timestep = env.physics_timestep or robot.physics_timestep
    steps = 1.0 / (rate * timestep)
    if abs(steps - round(steps)) > 1e-6 or round(steps) < 1:
        raise ConfigError(f"env.physics_timestep: {timestep} s gives {steps:.3f} physics steps per policy step at "
                          f"{rate} Hz (expected a whole number >= 1)")
    return ControlTiming(rate, timestep, round(steps))


PRESETS = ("default", "paper")


def preset(name: str) -> TrainConfig:
    """`default`: the CPU setup (512 envs, one observation frame: the LSTM remembers). `paper`: Table II."""
    if name == "default":
        # entropy 0.005 keeps exploring with few samples per update; the critic sees privileged state and
        # needs no memory, and an MLP critic halves the update (docs/training.md)
        return TrainConfig(observation=ObservationSpec(layout="lean"),
                           algorithm=AlgorithmConfig(entropy_coef=0.005),
                           model=ModelConfig(critic_temporal=False))
    if name == "paper":
        return TrainConfig(
            env=EnvConfig(num_envs=4096),
            observation=ObservationSpec(layout="paper"),
            algorithm=AlgorithmConfig(num_learning_epochs=2, gamma=0.994, lam=0.95, entropy_coef=0.001,
                                      learning_rate=1e-5),
            model=ModelConfig(arch="lstm", rnn_hidden_dim=128),
        )
    raise ConfigError(f"preset: expected one of {', '.join(PRESETS)}, got {name!r}")


def parse_override(text: str) -> tuple[str, Any]:
    """'env.num_envs=256' -> ('env.num_envs', 256); the value is YAML: [0.5, 1.0], true, null, 3e-4."""
    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise ConfigError(f"--set {text!r}: expected section.field=value, e.g. env.num_envs=256")
    try:
        return key.strip(), yaml.safe_load(value)
    except yaml.YAMLError:
        return key.strip(), value


def apply_overrides(cfg: TrainConfig, overrides: list[str]) -> TrainConfig:
    """A new config with each 'section.field=value' (or 'section.mapping.key=value') applied and checked."""
    data = cfg.to_dict()
    keys = [parse_override(text)[0] for text in overrides]
    if "observation.layout" in keys:
        # a new layout brings its own frame counts unless they are set too
        for name in ("actor_frames", "critic_frames"):
            if f"observation.{name}" not in keys:
                data["observation"][name] = None
    for text in overrides:
        key, value = parse_override(text)
        parts = key.split(".")
        node = data
        for depth, part in enumerate(parts):
            if not isinstance(node, dict) or part not in node:
                close = difflib.get_close_matches(part, list(node) if isinstance(node, dict) else [], n=1)
                hint = f" (did you mean {'.'.join([*parts[:depth], close[0]])}?)" if close else ""
                raise ConfigError(f"{'.'.join(parts[:depth + 1])}: unknown setting{hint}")
            if depth == len(parts) - 1:
                node[part] = value
            else:
                node = node[part]
    return TrainConfig.from_dict(data)


def _refuse_unknown(data: dict[str, Any], hints: dict[str, Any], path: str) -> None:
    for key in data:
        if key not in hints:
            close = difflib.get_close_matches(str(key), list(hints), n=1)
            hint = f" (did you mean {path}{close[0]}?)" if close else ""
            raise ConfigError(f"{path}{key}: unknown setting{hint}")


def _rebuild(cls: type, data: Any, section: str) -> Any:
    """One table from a mapping, its values coerced to the declared types."""
    if not isinstance(data, dict):
        raise ConfigError(f"{section}: expected a mapping, got {data!r}")
    field_names = {f.name for f in dataclasses.fields(cls)}
    hints = {k: v for k, v in typing.get_type_hints(cls).items() if k in field_names}
    _refuse_unknown(data, hints, f"{section}.")
    kwargs = {name: _coerce(value, hints[name]) for name, value in data.items()}
    try:
        return cls(**kwargs)
    except (ObservationSpecError, RewardsConfigError) as exc:
        raise ConfigError(str(exc)) from None


def _plain(value: Any) -> Any:
    if isinstance(value, ObservationSpec):
        data = value.to_dict()
        del data["actor_terms"]
        return data
    if dataclasses.is_dataclass(value):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    return value


def _coerce(value: Any, hint: Any) -> Any:
    """YAML shapes into the declared type (lists into tuples, ints into floats); the checks come after."""
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        options = [option for option in typing.get_args(hint) if option is not type(None)]
        if value is None:
            return None
        for option in options:
            coerced = _coerce(value, option)
            if _matches(coerced, option):
                return coerced
        return value
    if hint is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if origin is tuple and isinstance(value, list):
        args = typing.get_args(hint)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0]) for v in value)
        if len(args) == len(value):
            return tuple(_coerce(v, a) for v, a in zip(value, args, strict=True))
        return tuple(value)
    if origin is dict and isinstance(value, dict):
        value_hint = typing.get_args(hint)[1]
        return {k: _coerce(v, value_hint) for k, v in value.items()}
    return value


def _matches(value: Any, hint: Any) -> bool:
    origin = typing.get_origin(hint)
    if origin is not None:
        return isinstance(value, origin)
    if hint is float:
        return _is_number(value)
    return isinstance(value, hint)
