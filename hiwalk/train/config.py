"""The whole training configuration: one table per concern, presets and CLI overrides.

    cfg = preset("default")                                  # or preset("paper"): Table II of the paper
    cfg = apply_overrides(cfg, ["env.num_envs=256", "randomization.friction=[0.5, 1.0]"])

Each table is a pydantic dataclass (hiwalk.train.sections): every value is checked when a config is built, and
a bad one raises `ConfigError` with one line naming the field, e.g. "env.num_envs: expected greater than or
equal to 1, got 0". Values given on the command line are read as YAML. `hiwalk-train --list-config` lists every
field with its type, default and meaning (the fields' descriptions).
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
import types
import typing
from dataclasses import dataclass
from typing import Annotated, Any, Literal

import yaml
from pydantic import AfterValidator, BeforeValidator, Field, InstanceOf, TypeAdapter, ValidationError
from pydantic.dataclasses import dataclass as pydantic_dataclass

from hiwalk.observation import ObservationSpec, ObservationSpecError
from hiwalk.robot import Robot
from hiwalk.schema import describe_validation_error
from hiwalk.terrain.config import TerrainConfig
from hiwalk.train.names import PRESETS
from hiwalk.train.rewards_config import RewardsConfig
from hiwalk.train.sections import ConfigError, Flag, Integer, Name, Number, section

Arch = Literal["lstm", "gru", "mlp", "cnn1d"]


def _pair(value: Any) -> Any:
    if isinstance(value, (list, tuple)) and len(value) == 2:
        return value
    raise ValueError(f"expected [low, high], got {value!r}")


def _ordered(pair: tuple[float, float]) -> tuple[float, float]:
    if pair[0] > pair[1]:
        raise ValueError(f"expected low <= high, got [{pair[0]}, {pair[1]}]")
    return pair


def interval(lo: float | None = None, item: Any = Number) -> Any:
    """A [low, high] pair with low <= high, both >= lo."""
    bounded = item if lo is None else Annotated[item, Field(ge=lo)]
    return Annotated[tuple[bounded, bounded], BeforeValidator(_pair), AfterValidator(_ordered)]


def names(count: int) -> Any:
    """A field type: `count` non-empty joint names."""
    return Annotated[tuple[Name, ...], Field(min_length=count, max_length=count)]


def _device(value: str) -> str:
    if value == "cpu" or value.startswith("cuda"):
        return value
    raise ValueError(f"expected cpu or cuda[:N], got {value!r}")


Sizes = Annotated[tuple[Annotated[Integer, Field(ge=1)], ...], Field(min_length=1)]


@section("env")
class EnvConfig:
    num_envs: Integer = Field(512, ge=1, description="parallel environments")
    episode_length_s: Number = Field(20.0, gt=0, description="s, longest episode")
    policy_rate_hz: Number | None = Field(None, gt=0, description="Hz; null: robot.yaml's")
    physics_timestep: Number | None = Field(None, gt=0, description="s; null: robot.yaml's")
    action_scale: Number = Field(0.25, gt=0, description="rad, target = default + scale * clip(action)")
    action_clip: Number = Field(10.0, gt=0, description="actions are clipped to [-this, this]")
    backend: Literal["mujoco_batch", "warp"] = Field(
        "mujoco_batch", description="physics: MuJoCo's CPU batch, or warp: MuJoCo Warp, hiwalk[gpu]")
    num_threads: Integer = Field(0, ge=0, description="physics threads; 0: every core")
    fall_height: Number = Field(0.3, gt=0, description="m, pelvis height that ends an episode")
    fall_tilt: Number = Field(1.0, gt=0, le=math.pi, description="rad, base tilt that ends an episode")
    contact_force: Number = Field(5.0, gt=0, description="N, normal force of a foot in contact")


@section("gait")
class GaitConfig:
    """Humanoid-Gym's phase clock and sine reference; the left leg swings in the second half of each cycle."""

    cycle_time: Number = Field(0.5, gt=0, description="s, one gait cycle")
    swing_amplitude: Number = Field(0.15, ge=0, description="rad of hip pitch at mid-swing")
    left_leg: names(3) = Field(("l_hip_pitch", "l_knee", "l_ankle_pitch"),
                               description="hip, knee and ankle pitch joints of the left leg")
    right_leg: names(3) = Field(("r_hip_pitch", "r_knee", "r_ankle_pitch"),
                                description="hip, knee and ankle pitch joints of the right leg")
    # The signs follow the Hi's joint axes (negative hip pitch swings the thigh forward, positive knee flexes).
    swing_gains: Annotated[tuple[Number, ...], Field(min_length=3, max_length=3)] = Field(
        (-1.0, 2.0, -1.0), description="offset of hip, knee and ankle pitch per unit of swing_amplitude")
    arms: names(2) = Field(("l_shoulder_pitch", "r_shoulder_pitch"), description="left and right arm joints")
    arm_amplitude: Number = Field(0.25, ge=0, description="rad; each arm follows the opposite hip")
    double_support: Number = Field(0.1, ge=0, le=1, description="|sin| below this: both feet in stance")
    standing_clock: Literal["runs", "holds"] = Field("holds", description=(
        "under a standing command the gait clock holds at the end of the step, or runs on (hiwalk-policy/3)"))


@section("commands")
class CommandConfig:
    lin_vel_x: interval() = Field((-0.4, 0.8), description="m/s, base frame")
    lin_vel_y: interval() = Field((-0.3, 0.3), description="m/s, base frame")
    ang_vel_z: interval() = Field((-0.8, 0.8), description="rad/s")
    resample_interval_s: Number = Field(4.0, gt=0, description="s between new commands")
    standing_fraction: Number = Field(0.25, ge=0, le=1, description="share of zero (standing) commands")
    single_axis_fraction: Number = Field(0.3, ge=0, le=1, description=(
        "share of the others with one axis only, the rest zero (turning on the spot, stepping sideways)"))
    edge_fraction: Number = Field(0.3, ge=0, le=1, description=(
        "share of the moving commands with one of their axes at its range's edge (top speed, fastest turn, "
        "widest side-step), the others as drawn"))
    # legged_gym zeroes small commands too: a command just off zero asks for stepping that a network can hardly
    # tell from standing, and without a gap between the two it learns a dead zone (no turn at 0.4 rad/s).
    standing_deadband: Annotated[tuple[Annotated[Number, Field(ge=0, le=1)], ...],
                                 Field(min_length=3, max_length=3)] = Field((0.1, 0.1, 0.2), description=(
            "vx, vy (m/s), wz (rad/s): an axis within this is zero, a command with every axis zero stands; "
            "single-axis draws come from outside it; the deploy zeroes an operator's command the same way"))


@section("randomization")
class RandomizationConfig:
    """Per-environment ranges, sampled uniformly at every reset; pushes also on their interval.

    A range [x, x] fixes the value; `enabled: false` gives every environment the nominal robot (hi.xml as it is:
    constant torque limits, no torsional friction), no pushes, no latency, no initial-state noise and no
    observation noise (for evaluation). Where each default range comes from: docs/training.md.
    """

    enabled: Flag = Field(True, description="false: the nominal robot, no pushes, latency or noise")
    friction: interval(0.0) = Field((0.3, 1.5), description="sliding friction, every geom")
    link_mass_scale: interval(0.01) = Field((0.9, 1.1), description="each link's mass, independently")
    added_base_mass: interval() = Field((-0.5, 1.5), description="kg on the base link")
    base_com_offset: interval() = Field((-0.02, 0.02), description="m, each axis")
    kp_scale: interval(0.0) = Field((0.85, 1.15), description="PD stiffness scale")
    kd_scale: interval(0.0) = Field((0.85, 1.15), description="PD damping scale")
    motor_strength: interval(0.01) = Field((0.85, 1.15), description="torque limit scale")
    joint_damping_scale: interval(0.0) = Field((0.8, 1.2), description="joint damping scale")
    joint_armature_scale: interval(0.0) = Field((0.5, 1.5), description="armature scale, each motor model")
    joint_frictionloss: interval(0.0) = Field((0.0, 0.05), description="Nm, every joint")
    encoder_bias: interval() = Field((-0.02, 0.02), description="rad, each joint")
    action_latency_physics_steps: interval(0, Integer) = Field(
        (0, 4), description="physics steps of action delay (0-20 ms at 5 ms)")
    no_load_speed_scale: interval(0.01) = Field((0.8, 1.2), description="each motor model")
    contact_timeconst: interval(0.001) = Field((0.01, 0.04), description="s, solref[0], every geom")
    contact_dampratio: interval(0.01) = Field((1.0, 2.0), description="solref[1], every geom")
    torsional_friction: interval(0.0) = Field((0.005, 0.2), description="m, the feet (condim 4)")
    push_interval_s: Number = Field(5.0, gt=0, description="s between pushes")
    push_lin_vel: Number = Field(1.2, ge=0, description="m/s, max xy kick of the base, each axis, at full level")
    push_start_level: Number = Field(0.4, gt=0, le=1, description=(
        "share of push_lin_vel an environment starts at; the push curriculum (1: none)"))
    push_level_step: Number = Field(0.1, ge=0, le=1, description=(
        "level gained by an episode that reaches its time limit, lost by one that falls"))
    push_ang_vel: Number = Field(0.4, ge=0, description="rad/s, max kick about each base axis")
    init_joint_pos: Number = Field(0.1, ge=0, description="rad, around the default pose")
    init_joint_vel: Number = Field(0.1, ge=0, description="rad/s")
    init_base_lin_vel: Number = Field(0.1, ge=0, description="m/s, each axis")
    init_base_ang_vel: Number = Field(0.1, ge=0, description="rad/s, each axis")
    init_base_yaw: Number = Field(math.pi, ge=0, le=math.pi, description="rad, heading drawn in [-this, this]")
    identified: dict[str, Number] = Field(default_factory=dict, description=(
        "MODEL.TERM: hiwalk-sysid's motors, the centres the motor draws go around (hiwalk-train --identified)"))


@section("algorithm")
class AlgorithmConfig:
    """rsl-rl PPO arguments, by their rsl-rl names."""

    num_learning_epochs: Integer = Field(5, ge=1, description="passes over each batch")
    num_mini_batches: Integer = Field(4, ge=1, description="mini-batches per pass")
    clip_param: Number = Field(0.2, gt=0, description="PPO ratio clip")
    gamma: Number = Field(0.994, ge=0, le=1, description="discount")
    lam: Number = Field(0.95, ge=0, le=1, description="GAE lambda")
    value_loss_coef: Number = Field(1.0, ge=0, description="weight of the value loss")
    entropy_coef: Number = Field(0.001, ge=0, description="weight of the entropy bonus")
    learning_rate: Number = Field(1e-3, gt=0, description="Adam step size (adapted by the schedule)")
    max_grad_norm: Number = Field(1.0, gt=0, description="gradient norm clip")
    use_clipped_value_loss: Flag = Field(True, description="clip the value update like the policy's")
    schedule: Literal["adaptive", "fixed"] = Field(
        "adaptive", description="adaptive: the learning rate follows desired_kl")
    desired_kl: Number = Field(0.01, gt=0, description="target KL divergence of the adaptive schedule")


@section("model")
class ModelConfig:
    """Arguments of hiwalk.train.models, by their names there."""

    arch: Arch = Field("lstm", description="network family of the actor")
    rnn_hidden_dim: Integer = Field(128, ge=1, description="recurrent state size (lstm, gru)")
    mirror: Flag = Field(True, description="an lstm or gru actor is left-right symmetric by construction: it "
                                           "averages its actions with those for the mirrored observation")
    actor_hidden_dims: Sizes = Field((256, 128), description="actor MLP layer widths")
    critic_hidden_dims: Sizes = Field((256, 256, 128), description="critic MLP layer widths")
    critic_temporal: Flag = Field(True, description="the critic has a temporal module like the actor's (else an MLP)")
    conv_channels: Sizes = Field((32, 32), description="cnn1d channels per layer")
    kernel_size: Integer = Field(3, ge=1, description="cnn1d kernel size")
    activation: Literal["elu", "relu", "tanh", "selu", "lrelu", "sigmoid", "identity"] = Field(
        "elu", description="hidden layer activation")
    init_noise_std: Number = Field(1.0, gt=0, description="initial action noise std")
    obs_normalization: Flag = Field(True, description="running mean/std normalisation of observations")


@section("runner")
class RunnerConfig:
    num_steps_per_env: Integer = Field(24, ge=1, description="policy steps per env per iteration")
    max_iterations: Integer = Field(1500, ge=1, description="train until this iteration")
    save_interval: Integer = Field(50, ge=1, description="iterations between checkpoints")
    experiment_name: Name = Field("hiwalk", description="rsl-rl experiment name")
    logger: Literal["tensorboard", "csv", "wandb"] = Field(
        "tensorboard", description="metrics.csv always; also tensorboard, or wandb (hiwalk[wandb])")
    device: Annotated[str, Field(strict=True), AfterValidator(_device)] = Field(
        "cpu", description="torch device: cpu or cuda[:N]")
    seed: Integer = Field(0, ge=0, description="random seed")


@section("init")
class InitConfig:
    """A run whose actor starts from a policy file (`hiwalk-train --init-policy FILE`, hiwalk.train.init_policy)."""

    policy: Name | None = Field(None, description="the ONNX policy file the actor was loaded from (null: a "
                                                  "fresh actor)")
    policy_sha256: Annotated[str, Field(strict=True, pattern=r"^[0-9a-f]{64}$")] | None = Field(
        None, description="SHA-256 of that file's bytes")
    critic_warmup_iterations: Integer = Field(30, ge=0, description=(
        "first iterations of a loaded actor's run in which only the fresh critic learns"))
    noise_std: Number = Field(0.2, gt=0, description=(
        "initial action noise std of a loaded actor (model.init_noise_std is a fresh one's)"))


@pydantic_dataclass
class TrainConfig:
    env: EnvConfig = Field(default_factory=EnvConfig)
    gait: GaitConfig = Field(default_factory=GaitConfig)
    commands: CommandConfig = Field(default_factory=CommandConfig)
    randomization: RandomizationConfig = Field(default_factory=RandomizationConfig)
    terrain: TerrainConfig = Field(default_factory=TerrainConfig)
    observation: InstanceOf[ObservationSpec] = Field(default_factory=ObservationSpec)
    rewards: RewardsConfig = Field(default_factory=RewardsConfig)
    algorithm: AlgorithmConfig = Field(default_factory=AlgorithmConfig)
    model: ModelConfig = Field(default_factory=ModelConfig)
    runner: RunnerConfig = Field(default_factory=RunnerConfig)
    init: InitConfig = Field(default_factory=InitConfig)

    def validate(self) -> None:
        """Check every table again, e.g. after fields were edited in place."""
        TrainConfig.from_dict(self.to_dict())

    def to_dict(self) -> dict[str, Any]:
        """Plain nested dicts and lists, for logs, checkpoints and ONNX metadata."""
        data = {}
        for f in dataclasses.fields(self):
            table = getattr(self, f.name)
            if isinstance(table, ObservationSpec):
                data[f.name] = {k: v for k, v in table.to_dict().items() if k != "actor_terms"}
            else:
                data[f.name] = plain_data(dataclasses.asdict(table))
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        """Build from nested dicts (as `to_dict` gives or YAML holds); missing keys keep their defaults."""
        if not isinstance(data, dict):
            raise ConfigError(f"config: expected a mapping of sections, got {type(data).__name__}")
        if isinstance(data.get("observation"), dict):
            try:
                data = {**data, "observation": ObservationSpec.from_dict(data["observation"])}
            except ObservationSpecError as exc:
                raise ConfigError(str(exc)) from None
        try:
            return _TRAIN_CONFIG.validate_python(data)
        except ValidationError as exc:
            raise ConfigError(describe_validation_error(exc, data)) from None


_TRAIN_CONFIG = TypeAdapter(TrainConfig)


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



def preset(name: str) -> TrainConfig:
    """`default`: the CPU setup (512 envs, one observation frame: the LSTM remembers; a mirrored actor).
    `paper`: Table II, its actor as the paper has it, unmirrored."""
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
            model=ModelConfig(arch="lstm", rnn_hidden_dim=128, mirror=False),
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


def plain_data(value: Any) -> Any:
    """Tuples as lists, all the way down: the shape YAML and JSON give back."""
    if isinstance(value, dict):
        return {k: plain_data(v) for k, v in value.items()}
    if isinstance(value, (tuple, list)):
        return [plain_data(v) for v in value]
    return value


def list_config(cfg: TrainConfig) -> list[str]:
    """Every setting, one a line: `section.field = value  (type)  meaning`, a mapping one line per key; the
    values are `cfg`'s, written as `--set` reads them."""
    lines = []
    values = cfg.to_dict()
    for table in dataclasses.fields(TrainConfig):
        section_type = type(getattr(cfg, table.name))
        described = getattr(section_type, "__pydantic_fields__", None)
        for f in dataclasses.fields(section_type):
            if described is not None:
                hint, meaning = described[f.name].annotation, described[f.name].description or ""
            else:
                hint, meaning = typing.get_type_hints(section_type)[f.name], f.metadata.get("description", "")
            value = values[table.name][f.name]
            key = f"{table.name}.{f.name}"
            if isinstance(value, dict):
                _, item = typing.get_args(_unannotated(hint))
                lines += [f"{key}.{name} = {json.dumps(v)}  ({type_name(item)})  {meaning}"
                          for name, v in value.items()]
            else:
                lines.append(f"{key} = {json.dumps(value)}  ({type_name(hint)})  {meaning}")
    return lines


def type_name(hint: Any) -> str:
    """A field's type in a user's words: `integer`, `[number, number]`, `one of 'a', 'b'`, `number or null`."""
    hint = _unannotated(hint)
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin is Literal:
        return "one of " + ", ".join(str(a) for a in args)
    if origin in (typing.Union, types.UnionType):
        return " or ".join(type_name(a) for a in args)
    if origin is tuple:
        items = [type_name(a) for a in args if a is not Ellipsis]
        return f"[{items[0]}, ...]" if Ellipsis in args else f"[{', '.join(items)}]"
    if origin is dict:
        return f"mapping of {type_name(args[0])} to {type_name(args[1])}"
    return _SCALARS.get(hint, getattr(hint, "__name__", str(hint)))


_SCALARS: dict[Any, str] = {bool: "true or false", int: "integer", float: "number", str: "text",
                            type(None): "null"}


def _unannotated(hint: Any) -> Any:
    while typing.get_origin(hint) is Annotated:
        hint = typing.get_args(hint)[0]
    return hint
