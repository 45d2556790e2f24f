"""The evaluation trials: an exported policy in batched simulation (hiwalk.eval.rollout), scored by
`hiwalk.eval.metrics` and `hiwalk.eval.command_space` against the floors.

Five trials, each one batch of environments run once through one OnnxPolicy:

    random        training command ranges and resampling, training pushes off  -> fall_rate, tracking errors
    push          walking at walk_speed, one push per robot at a random gait phase, `episodes` robots at each
                  speed of the push curve (push_speed among them)                -> push_survival, push curve
    coordination  command (walk_speed, 0, 0)                 -> arm-leg coordination; feet, torques, power
    grid          a steady command per robot over the trained ranges (each axis alone, forward + turn,
                  forward + sideways), grid_episodes robots per point -> the worst tracking error per axis
    standing      walk, a zero command, walk again           -> stopping, standing still, starting again
    terrain       walking and standing on bumps, blocks, stairs and slopes (hiwalk.eval.terrain_trials)

`EvalConfig.terrain` puts the first five on a terrain of the tools' specs instead of the plane.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from hiwalk.eval.command_space import effort_metrics, grid_points, grid_tracking, standing_metrics
from hiwalk.eval.config import EvalConfig
from hiwalk.eval.errors import EvalError
from hiwalk.eval.metrics import (
    fall_rate,
    gait_metrics_over,
    steps_of,
    tracking_metrics,
)
from hiwalk.eval.rollout import (
    Rollout,
    env_config,
    hold_commands,
    load_policy,
    make_env,
    randomization_for,
    rollout,
)
from hiwalk.eval.settings import GAIT_SETTLE_S, TRIALS
from hiwalk.eval.terrain_trials import TERRAIN_FLOORS, terrain_trial
from hiwalk.policy import PolicyMetadata
from hiwalk.robot import Robot, load_robot
from hiwalk.train.config import GaitConfig

if TYPE_CHECKING:
    from hiwalk.train.env import HiWalkEnv

log = logging.getLogger(__name__)
PUSH_AT_S = 3.0                      # the push comes at a random gait phase in the cycle after this
PUSH_WINDOW_S = 3.0
PUSH_CURVE = (0.5, 0.75, 1.0, 1.25, 1.5)   # m/s
STAND_WALK_S = 3.0                   # standing trial: walk, stand (zero command), walk again
STAND_S = 4.0
STOP_WITHIN_S = 1.0                  # a stop or a start is due within this; standing is scored after it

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
    **TERRAIN_FLOORS,
}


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
    """A floor as the table prints it: `>= x`, `<= y` or `x .. y`."""
    low, high = FLOORS[name]
    if low is not None and high is not None:
        return f"{low:g} .. {high:g}"
    return f">= {low:g}" if low is not None else f"<= {high:g}"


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
            effort: bool = False, terrain: dict[str, Any] | None = None) -> tuple[HiWalkEnv, Rollout]:
        """`robots` robots for `seconds` on `terrain` (default: the config's); `command(env)` makes the trial's
        `before_step`."""
        if terrain is None and self.cfg.terrain is not None:
            terrain = self.cfg.terrain.table()
        cfg = env_config(self.metadata, robots, seconds, self.randomization, commands, terrain)
        env = make_env(cfg, self.robot, self.cfg.seed + seed_offset)
        policy = load_policy(self.policy_path, self.robot, robots)
        before_step = command(env) if command is not None else None
        return env, rollout(env, policy, steps_of(seconds, self.dt), before_step=before_step, effort=effort)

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
        n, cycle_steps = self.cfg.episodes * len(speeds), steps_of(self.metadata.cycle_time, self.dt)
        rng = np.random.default_rng(self.cfg.seed)
        speed = np.repeat(speeds, self.cfg.episodes)
        angle = rng.uniform(0.0, 2.0 * np.pi, n)
        push_step = steps_of(PUSH_AT_S, self.dt) + rng.integers(0, cycle_steps, n)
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
        rows = np.arange(steps_of(GAIT_SETTLE_S, dt), data.valid.shape[0])
        gait = gait_metrics_over(data, rows, walkers, min_samples=steps_of(self.metadata.cycle_time, dt))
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
        metrics, rows = grid_tracking(data, points, steps_of(GAIT_SETTLE_S, self.dt))
        return metrics, {"seconds": data.time[-1], "settle_s": GAIT_SETTLE_S, "robots_per_point": per_point,
                         "points": rows}

    def standing(self) -> tuple[dict[str, float], dict[str, Any]]:
        n, dt = self.cfg.episodes, self.dt
        stop_step, restart_step = steps_of(STAND_WALK_S, dt), steps_of(STAND_WALK_S + STAND_S, dt)
        walk = np.tile([self.cfg.walk_speed, 0.0, 0.0], (n, 1))

        def command(k: int) -> np.ndarray:
            return walk * (not stop_step <= k < restart_step)

        seconds = 2 * STAND_WALK_S + STAND_S
        _, data = self.run(n, seconds, 4, commands=self.held(seconds),
                           command=lambda env: hold_commands(env, command))
        metrics, details = standing_metrics(data, stop_step, restart_step, self.cfg.walk_speed,
                                            steps_of(STOP_WITHIN_S, dt), steps_of(self.metadata.cycle_time, dt))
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
    randomization, randomization_source = randomization_for(cfg.randomization, metadata, policy_path, log)
    traces = Traces(gait_cycle_s=metadata.cycle_time)
    trials = _Trials(policy_path, metadata, robot, cfg, randomization, traces)
    runs = {"random": ("random_commands", trials.random_commands), "push": ("push", trials.push),
            "coordination": ("coordination", trials.coordination), "grid": ("grid", trials.grid),
            "standing": ("standing", trials.standing), "terrain": ("terrain", lambda: terrain_trial(trials))}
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
