"""The evaluation suite: an exported policy in batched simulation, scored by `hiwalk.eval.metrics`.

Five trials, each one batch of environments run once through one OnnxPolicy:

    random        training command ranges and resampling, training pushes off  -> fall_rate, tracking errors
    push          walking at walk_speed, one push per robot at a random gait phase, `episodes` robots at each
                  speed of the push curve (push_speed among them)                -> push_survival, push curve
    coordination  command (walk_speed, 0, 0)                 -> arm-leg coordination; feet, torques, power
    grid          a steady command per robot over the trained ranges (each axis alone, forward + turn,
                  forward + sideways), grid_episodes robots per point -> the worst tracking error per axis
    standing      walk, a zero command, walk again           -> stopping, standing still, starting again

An episode is one environment from its start to its first fall or the end of the trial: the environment resets
a fallen robot itself (as in training), and what it does after that is not recorded. The environment is
configured from the policy's metadata (observation spec, rate, gait cycle, action scale and clip, command
ranges), so the policy acts as it did in training. `evaluate_run` scores a deploy run folder with the same
metric functions, where the robot's own measurements allow.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml

from hiwalk.deploy.telemetry import read_cycles, read_events, read_meta
from hiwalk.eval.command_space import effort_metrics, grid_points, grid_tracking, standing_metrics
from hiwalk.eval.metrics import (
    arm_leg_correlation,
    cycle_mean,
    fall_rate,
    gait_symmetry_index,
    swing_amplitude_deg,
    symmetry_index,
    tracking_error,
)
from hiwalk.observation import ObservationSpec
from hiwalk.policy import OnnxPolicy, PolicyMetadata, check_compatible
from hiwalk.robot import Robot, load_robot
from hiwalk.train.config import ConfigError, GaitConfig, TrainConfig

if TYPE_CHECKING:
    from hiwalk.train.env import HiWalkEnv

RANDOMIZATION_LEVELS = ("train", "off")
TRIALS = ("random", "push", "coordination", "grid", "standing")
TRACKING_SETTLE_S = 1.0
GAIT_SETTLE_S = 2.0
PUSH_AT_S = 3.0                      # the push comes at a random gait phase in the cycle after this
PUSH_WINDOW_S = 3.0
PUSH_CURVE = (0.5, 0.75, 1.0, 1.25, 1.5)   # m/s
STAND_WALK_S = 3.0                   # standing trial: walk, stand (zero command), walk again
STAND_S = 4.0
STOP_WITHIN_S = 1.0                  # a stop or a start is due within this; standing is scored after it
RUN_CONFIG_FILE = "config.yaml"  # a training run's config, beside the policy when it was exported there

# (low, high) bounds a metric must stay within; None: unbounded on that side.
FLOORS: dict[str, tuple[float | None, float | None]] = {
    "fall_rate": (None, 0.02),
    "vx_tracking_error": (None, 0.1),
    "yaw_rate_tracking_error": (None, 0.15),
    "push_survival": (0.9, None),
    "arm_leg_correlation_left": (0.7, None),
    "arm_leg_correlation_right": (0.7, None),
    "swing_amplitude_deg_left": (10.0, 35.0),
    "swing_amplitude_deg_right": (10.0, 35.0),
    "gait_symmetry_index": (None, 10.0),        # percent: 10 % = 0.10 of the left/right mean
    "hip_swing_symmetry_index": (None, 10.0),   # deploy runs: no foot contact measured, hip swing only
    "grid_vx_error": (None, 0.05),              # m/s, the worst grid point
    "grid_vy_error": (None, 0.05),              # m/s
    "grid_yaw_rate_error": (None, 0.1),         # rad/s
    "stop_s": (None, STOP_WITHIN_S),            # s from the zero command to the last step
    "stand_double_support": (0.95, None),       # share of the standing time with both feet down
    "stand_drift_speed": (None, 0.05),          # m/s of the base while standing
    "stand_arm_swing_deg": (None, 5.0),         # the arms at rest: shoulder pitch P98 - P2
    "start_s": (None, STOP_WITHIN_S),           # s from a new command to half its speed
}


class EvalError(ValueError):
    """An evaluation that cannot run as asked; the message is one line naming the file or field."""


@dataclass
class EvalConfig:
    episodes: int = 100                  # robots per trial (the push trial: per push speed)
    episode_s: float = 20.0              # the random-command and coordination trials
    seed: int = 1000                     # held-out seeds: training uses 0..
    randomization: str = "train"         # "train" (the training ranges) | "off" (nominal model)
    push_speed: float = 1.0              # m/s, the push that push_survival scores
    walk_speed: float = 0.4              # m/s, the push, coordination and standing trials
    grid_episodes: int | None = None     # robots per grid point; None: episodes // 5, at least 1
    grid_s: float = 10.0                 # each grid command held this long, scored after GAIT_SETTLE_S
    trials: tuple[str, ...] = TRIALS

    def validate(self) -> None:
        def number(value: Any) -> bool:
            return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)

        checks = (
            ("episodes", type(self.episodes) is int and self.episodes >= 1, "an integer >= 1"),
            ("episode_s", number(self.episode_s) and self.episode_s > 0, "a number of seconds > 0"),
            ("seed", type(self.seed) is int and self.seed >= 0, "an integer >= 0"),
            ("randomization", self.randomization in RANDOMIZATION_LEVELS,
             f"one of {', '.join(RANDOMIZATION_LEVELS)}"),
            ("push_speed", number(self.push_speed) and self.push_speed >= 0, "a speed >= 0 (m/s)"),
            ("walk_speed", number(self.walk_speed), "a speed (m/s)"),
            ("grid_episodes", self.grid_episodes is None or (type(self.grid_episodes) is int
                                                             and self.grid_episodes >= 1), "an integer >= 1"),
            ("grid_s", number(self.grid_s) and self.grid_s > GAIT_SETTLE_S,
             f"a number of seconds > {GAIT_SETTLE_S:g} (the settling time)"),
            ("trials", bool(self.trials) and set(self.trials) <= set(TRIALS),
             f"some of {', '.join(TRIALS)}"),
        )
        for name, ok, expected in checks:
            if not ok:
                raise EvalError(f"{name}: expected {expected}, got {getattr(self, name)!r}")

    @property
    def robots_per_grid_point(self) -> int:
        return self.grid_episodes if self.grid_episodes is not None else max(1, self.episodes // 5)


@dataclass
class Traces:
    """Signals of one robot for the plots (not in eval.json): gait over time, and velocity tracking."""

    gait_time: np.ndarray | None = None          # (T,) s
    shoulder_pitch: np.ndarray | None = None     # (T, 2) rad, (left, right)
    hip_pitch: np.ndarray | None = None          # (T, 2) rad, (left, right)
    tracking_time: np.ndarray | None = None      # (T,) s
    tracking: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)  # name: (actual, command)
    gait_cycle_s: float = GaitConfig.cycle_time


@dataclass
class EvalReport:
    source: str                          # the policy file or the run folder
    metrics: dict[str, float]            # NaN: not measurable (e.g. no robot survived to be measured)
    details: dict[str, Any] = field(default_factory=dict)
    config: EvalConfig | None = None     # None for a deploy run
    traces: Traces = field(default_factory=Traces)

    def floors(self) -> list[tuple[str, float, str, bool]]:
        """(metric, value, floor, passed) for each measured metric that has a floor; NaN fails."""
        rows = []
        for name, value in self.metrics.items():
            if name in FLOORS:
                low, high = FLOORS[name]
                passed = bool(np.isfinite(value)) and (low is None or value >= low) and \
                    (high is None or value <= high)
                rows.append((name, value, floor_text(name), passed))
        return rows

    @property
    def passed(self) -> bool:
        return all(passed for *_, passed in self.floors())

    def to_dict(self) -> dict[str, Any]:
        def plain(value: float) -> float | None:
            return float(value) if np.isfinite(value) else None

        return {
            "source": self.source,
            "config": None if self.config is None else dataclasses.asdict(self.config),
            "metrics": {name: plain(value) for name, value in self.metrics.items()},
            "floors": [{"metric": name, "value": plain(value), "floor": floor, "passed": passed}
                       for name, value, floor, passed in self.floors()],
            "passed": self.passed,
            "details": self.details,
        }


def floor_text(name: str) -> str:
    low, high = FLOORS[name]
    if low is not None and high is not None:
        return f"{low:g} .. {high:g}"
    return f">= {low:g}" if low is not None else f"<= {high:g}"


# ----------------------------------------------------------------------------------------------------------
# the environment a policy was trained in

def env_config(metadata: PolicyMetadata, num_envs: int, duration_s: float, randomization: dict[str, Any],
               commands: dict[str, Any] | None = None) -> TrainConfig:
    """The training environment as the policy's metadata describes it, for `num_envs` robots.

    Episodes outlast `duration_s`, so the environment never times out a robot that is still being recorded.
    """
    data = {
        "env": {"num_envs": num_envs, "episode_length_s": 2.0 * duration_s, "num_threads": 1,
                "policy_rate_hz": metadata.policy_rate_hz, "action_scale": metadata.action_scale,
                "action_clip": metadata.action_clip},
        "gait": {"cycle_time": metadata.cycle_time},
        "commands": commands if commands is not None else metadata.commands,
        "randomization": randomization,
    }
    try:
        cfg = TrainConfig.from_dict(data)
        cfg.observation = ObservationSpec.from_dict(metadata.observation)
        cfg.validate()
    except (ConfigError, ValueError) as exc:
        raise EvalError(f"policy metadata: {exc}") from None
    return cfg


def randomization_settings(level: str, policy_path: Path) -> tuple[dict[str, Any], str]:
    """The randomisation table for `level`, with training's random pushes off, and where its ranges come from.

    The metadata does not carry the ranges: a policy exported into its run directory takes them from the run's
    config.yaml, any other the training defaults.
    """
    if level == "off":
        return {"enabled": False}, "off (nominal model)"
    run_config = policy_path.parent / RUN_CONFIG_FILE
    table: dict[str, Any] = {}
    source = "training defaults"
    if run_config.is_file():
        try:
            table = dict((yaml.safe_load(run_config.read_text()) or {}).get("randomization", {}))
        except (yaml.YAMLError, AttributeError, TypeError, ValueError) as exc:
            raise EvalError(f"{run_config}: not a training config ({exc})") from None
        source = str(run_config)
    return {**table, "enabled": True, "push_lin_vel": 0.0, "push_ang_vel": 0.0}, source


def load_policy(policy_path: Path, robot: Robot, batch_size: int) -> OnnxPolicy:
    """The policy for `batch_size` robots, refused unless it was trained for this robot description.

    Raises PolicyFileError or PolicyMismatchError (one line each)."""
    policy = OnnxPolicy(policy_path, batch_size=batch_size)
    check_compatible(policy.metadata, robot, where=policy_path)
    return policy


# ----------------------------------------------------------------------------------------------------------
# one batched run

@dataclass
class Rollout:
    """Per policy step (axis 0) and robot (axis 1), the state after the step.

    `valid` is false from a robot's first fall on (the environment has reset it: not its episode any more).
    The fields after `qpos` are recorded when a trial scores them.
    """

    dt: float
    valid: np.ndarray             # (T, N) bool
    fell: np.ndarray              # (N,) bool
    command: np.ndarray           # (T, N, 3) vx, vy, wz
    vx: np.ndarray                # (T, N) m/s, base frame
    yaw_rate: np.ndarray          # (T, N) rad/s, base frame
    shoulder_pitch: np.ndarray    # (T, N, 2) rad, (left, right)
    hip_pitch: np.ndarray         # (T, N, 2) rad, (left, right)
    foot_contact: np.ndarray      # (T, N, 2) bool, (left, right)
    qpos: np.ndarray | None       # (T, N, nq) when asked for (video)
    vy: np.ndarray | None = None            # (T, N) m/s, base frame (leftward)
    base_xy: np.ndarray | None = None       # (T, N, 2) m, world
    foot_height: np.ndarray | None = None   # (T, N, 2) m, the sole sites above the floor
    foot_xy: np.ndarray | None = None       # (T, N, 2, 2) m, the sole sites in the world
    torque: np.ndarray | None = None        # (T, N, nu) Nm, each actuator
    joint_speed: np.ndarray | None = None   # (T, N, nu) rad/s, each actuator's joint

    @property
    def time(self) -> np.ndarray:
        return self.dt * np.arange(1, self.valid.shape[0] + 1)


class _Probe:
    """Reads what the metrics need from the environment's simulations, for every robot at once; `effort` adds
    the feet's positions and every actuator's torque and speed."""

    def __init__(self, env: HiWalkEnv, gait: GaitConfig, effort: bool = False) -> None:
        model, robot = env.backend.model, env.robot

        def qpos_address(joint: str) -> int:
            return int(model.jnt_qposadr[model.joint(joint).id])

        self.env, self.effort = env, effort
        self.shoulders = [qpos_address(j) for j in gait.arms]
        self.hips = [qpos_address(gait.left_leg[0]), qpos_address(gait.right_leg[0])]
        self.feet = [model.body(b).id for b in robot.links.feet]
        self.soles = [next(s for s in range(model.nsite) if model.site_bodyid[s] == foot) for foot in self.feet]
        self.actuator_dofs = [int(model.jnt_dofadr[model.actuator_trnid[a, 0]]) for a in range(model.nu)]

    def read(self) -> dict[str, np.ndarray]:
        read = self.env.backend.read
        qpos, qvel = read("qpos").numpy(), read("qvel").numpy()
        w, x, y, z = qpos[:, 3], qpos[:, 4], qpos[:, 5], qpos[:, 6]
        # the base x and y axes in the world (columns of the rotation matrix): base-frame velocities
        forward = np.stack([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)], axis=1)
        leftward = np.stack([2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)], axis=1)
        contact_force = read("cfrc_ext", self.feet).numpy()[:, :, 5]
        values = {"qpos": qpos, "vx": (forward * qvel[:, 0:3]).sum(1), "vy": (leftward * qvel[:, 0:3]).sum(1),
                  "yaw_rate": qvel[:, 5], "base_xy": qpos[:, 0:2],
                  "command": self.env.commands.command.numpy().copy(),
                  "shoulder_pitch": qpos[:, self.shoulders], "hip_pitch": qpos[:, self.hips],
                  "foot_contact": contact_force > self.env.cfg.env.contact_force}
        if self.effort:
            soles = read("site_xpos", self.soles).numpy()
            values.update(foot_height=soles[..., 2], foot_xy=soles[..., 0:2],
                          torque=read("actuator_force").numpy(), joint_speed=qvel[:, self.actuator_dofs])
        return values


def rollout(env: HiWalkEnv, policy: OnnxPolicy, steps: int,
            before_step: Callable[[int, np.ndarray], None] | None = None, keep_qpos: bool = False,
            effort: bool = False) -> Rollout:
    """Run every robot of `env` for `steps` policy steps; `before_step(k, alive)` may push or set commands."""
    import torch  # with the environment, as MuJoCo is: hiwalk-eval's --help and a run folder's score skip it

    probe = _Probe(env, env.cfg.gait, effort)
    n = env.num_envs
    alive = np.ones(n, dtype=bool)
    records: dict[str, list[np.ndarray]] = {}
    valid = np.zeros((steps, n), dtype=bool)
    policy.reset()
    obs = env.get_observations()["policy"].numpy()
    for k in range(steps):
        if before_step is not None:
            before_step(k, alive)
        observations, _, dones, _ = env.step(torch.from_numpy(policy(obs)))
        # no time-outs (episodes outlast the run): done means fallen; the env has already reset it
        fallen = dones.numpy().astype(bool)
        valid[k] = alive & ~fallen
        alive &= ~fallen
        if fallen.any():
            policy.reset(np.flatnonzero(fallen))
        for name, value in probe.read().items():
            if name != "qpos" or keep_qpos:
                records.setdefault(name, []).append(value)
        obs = observations["policy"].numpy()
    stacked = {name: np.stack(values) for name, values in records.items()}
    return Rollout(dt=env.policy_dt, valid=valid, fell=~alive, qpos=stacked.pop("qpos", None), **stacked)


def hold_commands(env: HiWalkEnv, command: Callable[[int], np.ndarray]) -> Callable[[int, np.ndarray], None]:
    """A `before_step` that gives every robot `command(k)` (N, 3) at step k, standing where it is zero."""
    import torch

    def before_step(k: int, alive: np.ndarray) -> None:
        values = torch.as_tensor(command(k), dtype=env.commands.command.dtype)
        env.commands.command[:] = values
        env.commands.standing[:] = (values == 0).all(dim=1)
    return before_step


def make_env(cfg: TrainConfig, robot: Robot, seed: int) -> HiWalkEnv:
    from hiwalk.train.env import HiWalkEnv  # MuJoCo loads here: argument errors and --help stay quick

    return HiWalkEnv(cfg, robot, device="cpu", seed=seed)


# ----------------------------------------------------------------------------------------------------------
# metrics over a rollout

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


def _mean_error(actual: np.ndarray, commanded: np.ndarray, dt: float, mask: np.ndarray) -> float:
    if not mask.any():
        return math.nan
    return tracking_error(actual, commanded, dt, settle_s=0.0, valid=mask)


def tracking_metrics(data: Rollout, cycle_time: float) -> dict[str, float]:
    """Mean absolute error of the gait-cycle mean velocity. The settling time (TRACKING_SETTLE_S) is longer
    than a cycle, so every scored window lies within one command and before any fall."""
    mask = tracking_mask(data.valid, data.command, data.dt)
    window = _steps(cycle_time, data.dt)
    return {"vx_tracking_error": _mean_error(cycle_mean(data.vx, window), data.command[..., 0], data.dt, mask),
            "yaw_rate_tracking_error": _mean_error(cycle_mean(data.yaw_rate, window), data.command[..., 2],
                                                   data.dt, mask)}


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


def _steps(seconds: float, dt: float) -> int:
    return max(1, round(seconds / dt))


def tracking_traces(data: Rollout, robot: int) -> tuple[np.ndarray, dict[str, tuple[np.ndarray, np.ndarray]]]:
    """(time, {name: (measured, command)}) of one robot; the measurement is NaN after its fall."""

    def masked(values: np.ndarray) -> np.ndarray:
        return np.where(data.valid[:, robot], values[:, robot], np.nan)

    return data.time, {"vx (m/s)": (masked(data.vx), data.command[:, robot, 0]),
                       "yaw rate (rad/s)": (masked(data.yaw_rate), data.command[:, robot, 2])}


# ----------------------------------------------------------------------------------------------------------
# the suite

@dataclass
class _Trials:
    """What the trials share: the policy file, its metadata, the robot, the settings and randomisation. Each
    trial runs one batch through a policy of its own batch size and returns its metrics and details."""

    policy_path: Path
    metadata: PolicyMetadata
    robot: Robot
    cfg: EvalConfig
    randomization: dict[str, Any]
    traces: Traces

    @property
    def dt(self) -> float:
        return 1.0 / self.metadata.policy_rate_hz

    def run(self, robots: int, seconds: float, seed_offset: int, commands: dict[str, Any] | None = None,
            command: Callable[[HiWalkEnv], Callable[[int, np.ndarray], None]] | None = None,
            effort: bool = False) -> tuple[HiWalkEnv, Rollout]:
        """`robots` robots for `seconds`; `command(env)` makes the trial's `before_step`."""
        cfg = env_config(self.metadata, robots, seconds, self.randomization, commands)
        env = make_env(cfg, self.robot, self.cfg.seed + seed_offset)
        policy = load_policy(self.policy_path, self.robot, robots)
        before_step = command(env) if command is not None else None
        return env, rollout(env, policy, _steps(seconds, self.dt), before_step=before_step, effort=effort)

    def held(self, seconds: float) -> dict[str, Any]:
        """Command settings under which the trial alone sets every command: no draws, no standing share."""
        return {**self.metadata.commands, "lin_vel_x": [0.0, 0.0], "lin_vel_y": [0.0, 0.0],
                "ang_vel_z": [0.0, 0.0], "standing_fraction": 0.0, "resample_interval_s": 2.0 * seconds}

    def walking(self) -> dict[str, Any]:
        return {**self.metadata.commands, "lin_vel_x": [self.cfg.walk_speed] * 2, "lin_vel_y": [0.0, 0.0],
                "ang_vel_z": [0.0, 0.0], "standing_fraction": 0.0}

    def random_commands(self) -> tuple[dict[str, float], dict[str, Any]]:
        _, data = self.run(self.cfg.episodes, self.cfg.episode_s, 0)
        shown = int(np.argmax(data.valid.sum(0)))  # the robot that walked longest
        self.traces.tracking_time, self.traces.tracking = tracking_traces(data, shown)
        metrics = {"fall_rate": fall_rate(data.fell), **tracking_metrics(data, self.metadata.cycle_time)}
        return metrics, {"episodes": self.cfg.episodes, "seconds": data.time[-1], "falls": int(data.fell.sum())}

    def push(self) -> tuple[dict[str, float], dict[str, Any]]:
        """Walking at walk_speed, each robot pushed once, in a random horizontal direction at a random time in
        the gait cycle after PUSH_AT_S, `episodes` robots at each speed of the push curve."""
        speeds = sorted({*PUSH_CURVE, self.cfg.push_speed})
        n, cycle_steps = self.cfg.episodes * len(speeds), _steps(self.metadata.cycle_time, self.dt)
        rng = np.random.default_rng(self.cfg.seed)
        speed = np.repeat(speeds, self.cfg.episodes)
        angle = rng.uniform(0.0, 2.0 * np.pi, n)
        push_step = _steps(PUSH_AT_S, self.dt) + rng.integers(0, cycle_steps, n)
        pushed = np.zeros(n, dtype=bool)

        def pusher(env: HiWalkEnv) -> Callable[[int, np.ndarray], None]:
            import torch

            def push(k: int, alive: np.ndarray) -> None:
                ids = np.flatnonzero((push_step == k) & alive)
                if not ids.size:
                    return
                pushed[ids] = True
                kick = torch.zeros(ids.size, env.backend.model.nv, dtype=torch.float64)
                kick[:, 0] = torch.from_numpy(speed[ids] * np.cos(angle[ids]))
                kick[:, 1] = torch.from_numpy(speed[ids] * np.sin(angle[ids]))
                env.backend.add_qvel(torch.from_numpy(ids), kick)
            return push

        seconds = PUSH_AT_S + self.metadata.cycle_time + PUSH_WINDOW_S
        _, data = self.run(n, seconds, 1, commands=self.walking(), command=pusher)
        survived = pushed & ~data.fell
        curve = {f"{v:g}": float(survived[speed == v].sum() / pushed[speed == v].sum())
                 if pushed[speed == v].any() else math.nan for v in speeds}
        details = {"seconds": data.time[-1], "command": [self.cfg.walk_speed, 0.0, 0.0], "push_at_s": PUSH_AT_S,
                   "speeds": speeds, "robots_per_speed": self.cfg.episodes, "curve": curve,
                   "pushed": int(pushed.sum()), "survived": int(survived.sum()),
                   "falls_before_push": int(n - pushed.sum())}
        return {"push_survival": curve[f"{self.cfg.push_speed:g}"]}, details

    def coordination(self) -> tuple[dict[str, float], dict[str, Any]]:
        env, data = self.run(self.cfg.episodes, self.cfg.episode_s, 2, commands=self.walking(), effort=True)
        dt = self.dt
        walkers = np.flatnonzero(~data.fell)
        rows = np.arange(_steps(GAIT_SETTLE_S, dt), data.valid.shape[0])
        gait = gait_metrics_over(data, rows, walkers, min_samples=_steps(self.metadata.cycle_time, dt))
        model = env.backend.model
        actuated = [model.joint(model.actuator_trnid[a, 0]).name for a in range(model.nu)]
        joints = {joint.name: joint for joint in self.robot.joints}
        limits = {"effort": np.array([joints[j].effort_limit for j in actuated]),
                  "velocity": np.array([joints[j].velocity_limit for j in actuated])}
        masses = env.backend.model_field("body_mass").numpy().sum(axis=1)
        effort, effort_details = effort_metrics(data, rows, walkers, limits, masses, actuated)
        if walkers.size:
            self.traces.gait_time = data.time[rows]
            self.traces.shoulder_pitch = data.shoulder_pitch[rows, walkers[0]]
            self.traces.hip_pitch = data.hip_pitch[rows, walkers[0]]
        details = {"command": [self.cfg.walk_speed, 0.0, 0.0], "seconds": data.time[-1],
                   "walkers": int(walkers.size), "falls": int(data.fell.sum()), "settle_s": GAIT_SETTLE_S,
                   **effort_details}
        return {**gait, **effort}, details

    def grid(self) -> tuple[dict[str, float], dict[str, Any]]:
        points = grid_points(self.metadata.commands)
        per_point = self.cfg.robots_per_grid_point
        commands = np.repeat(points, per_point, axis=0)
        _, data = self.run(len(commands), self.cfg.grid_s, 3, commands=self.held(self.cfg.grid_s),
                           command=lambda env: hold_commands(env, lambda k: commands))
        metrics, rows = grid_tracking(data, points, _steps(GAIT_SETTLE_S, self.dt))
        return metrics, {"seconds": data.time[-1], "settle_s": GAIT_SETTLE_S, "robots_per_point": per_point,
                         "points": rows}

    def standing(self) -> tuple[dict[str, float], dict[str, Any]]:
        n, dt = self.cfg.episodes, self.dt
        stop_step, restart_step = _steps(STAND_WALK_S, dt), _steps(STAND_WALK_S + STAND_S, dt)
        walk = np.tile([self.cfg.walk_speed, 0.0, 0.0], (n, 1))

        def command(k: int) -> np.ndarray:
            return walk * (not stop_step <= k < restart_step)

        seconds = 2 * STAND_WALK_S + STAND_S
        _, data = self.run(n, seconds, 4, commands=self.held(seconds),
                           command=lambda env: hold_commands(env, command))
        metrics, details = standing_metrics(data, stop_step, restart_step, self.cfg.walk_speed,
                                            _steps(STOP_WITHIN_S, dt), _steps(self.metadata.cycle_time, dt))
        return metrics, {"seconds": data.time[-1], "walk_s": STAND_WALK_S, "stand_s": STAND_S,
                         "scored_after_s": STOP_WITHIN_S, "falls": int(data.fell.sum()), **details}


def evaluate(policy_path: Path, cfg: EvalConfig, robot: Robot | None = None) -> EvalReport:
    """Run the trials `cfg.trials`. Raises EvalError, PolicyFileError or PolicyMismatchError (one line each)."""
    cfg.validate()
    policy_path = Path(policy_path)
    robot = robot or load_robot()
    metadata = load_policy(policy_path, robot, 1).metadata
    walk_range = metadata.commands.get("lin_vel_x", [cfg.walk_speed, cfg.walk_speed])
    if not walk_range[0] <= cfg.walk_speed <= walk_range[1]:
        raise EvalError(f"walk_speed: {cfg.walk_speed:g} m/s is outside the policy's trained forward range "
                        f"[{walk_range[0]:g}, {walk_range[1]:g}]")
    randomization, randomization_source = randomization_settings(cfg.randomization, policy_path)
    traces = Traces(gait_cycle_s=metadata.cycle_time)
    trials = _Trials(policy_path, metadata, robot, cfg, randomization, traces)
    runs = {"random": ("random_commands", trials.random_commands), "push": ("push", trials.push),
            "coordination": ("coordination", trials.coordination), "grid": ("grid", trials.grid),
            "standing": ("standing", trials.standing)}
    metrics: dict[str, float] = {}
    details: dict[str, Any] = {
        "robot": robot.name, "description_hash": robot.description_hash, "policy_arch": metadata.arch,
        "policy_iteration": metadata.iteration, "policy_rate_hz": metadata.policy_rate_hz,
        "randomization": randomization_source, "commands": metadata.commands,
    }
    for trial in TRIALS:
        if trial in cfg.trials:
            name, run = runs[trial]
            trial_metrics, details[name] = run()
            metrics.update(trial_metrics)
    return EvalReport(str(policy_path), metrics, details, cfg, traces)


# ----------------------------------------------------------------------------------------------------------
# a deploy run folder

def evaluate_run(folder: Path) -> EvalReport:
    """The gait metrics a deploy run allows: coordination, yaw tracking (IMU gyro), whether it fell.

    The robot measures neither its base velocity nor its foot contact, so there is no vx tracking and the
    symmetry index covers the hip swing only. Raises EvalError naming the folder.
    """
    folder = Path(folder)
    try:
        meta = read_meta(folder)
        cycles = read_cycles(folder)
        events = read_events(folder)
    except FileNotFoundError:
        raise EvalError(f"{folder}: not a deploy run folder (no meta.json; expected runs/deploy/<time>)") from None
    except (ValueError, OSError) as exc:
        raise EvalError(f"{folder}: unreadable run folder ({exc})") from None
    if not cycles:
        raise EvalError(f"{folder}: the run recorded no cycles (it ended before the loop started)")
    try:
        joints, states = meta["joint_names"], meta["states"]
        policy = meta["policy_metadata"]
        dt, cycle_time = 1.0 / policy["policy_rate_hz"], policy["cycle_time"]
        walking = cycles["state"] == states.index("walk")
        gait = GaitConfig()
        shoulder = cycles["position"][:, [joints.index(j) for j in gait.arms]].astype(float)
        hip = cycles["position"][:, [joints.index(gait.left_leg[0]), joints.index(gait.right_leg[0])]].astype(float)
        command = cycles["command"].astype(float)
        gyro_z = cycles["imu_gyro"][:, 2].astype(float)
        time = cycles["time"].astype(float)
    except (KeyError, TypeError, ValueError, ZeroDivisionError) as exc:
        raise EvalError(f"{folder}: not a deploy run this version can read (missing or bad {exc})") from None

    trips = [e for e in events if e.get("kind") == "trip"]
    fell = any(e.get("cause") == "tilt" for e in trips)
    # NaN commands outside WALK make each entry into walking a command change: settling restarts there
    track = tracking_mask(walking[:, None], command[:, None], dt)[:, 0]
    yaw = _mean_error(cycle_mean(gyro_z[:, None], _steps(cycle_time, dt))[:, 0], command[:, 2], dt, track)
    walked_for = steps_since_change(walking[:, None, None])[:, 0]
    moving = walking & (np.abs(np.nan_to_num(command)).max(1) > 0) & (walked_for >= _steps(GAIT_SETTLE_S, dt))
    if moving.sum() >= _steps(cycle_time, dt):
        gait_values = gait_metrics(shoulder[moving], hip[moving], None)
    else:
        gait_values = dict.fromkeys((*GAIT_METRICS, "hip_swing_symmetry_index"), math.nan)
    metrics = {"fall_rate": float(fell), "yaw_rate_tracking_error": yaw, **gait_values}
    traces = Traces(gait_cycle_s=cycle_time, gait_time=time[moving], shoulder_pitch=shoulder[moving],
                    hip_pitch=hip[moving], tracking_time=time,
                    tracking={"yaw rate (rad/s), IMU": (np.where(walking, gyro_z, np.nan), command[:, 2])})
    details = {"robot": meta.get("robot"), "policy": meta.get("policy"), "exit": meta.get("exit"),
               "message": meta.get("message"), "walking_s": float(walking.sum() * dt),
               "gait_samples_s": float(moving.sum() * dt),
               "trips": [{"t": e.get("t"), "cause": e.get("cause"), "detail": e.get("detail")} for e in trips]}
    return EvalReport(str(folder), metrics, details, None, traces)
