"""The batched simulation of an exported policy: the training environment rebuilt from the policy's metadata,
one batch of robots run through one OnnxPolicy, and what the trials score recorded per step (`Rollout`).

An episode is one environment from its start to its first fall or the end of the run: the environment resets
a fallen robot itself (as in training), and what it does after that is not recorded. The environment is
configured from the policy's metadata (observation spec, rate, gait cycle and joints, action scale and clip,
command ranges, randomisation ranges), so the policy acts as it did in training. A record of the older format
(hiwalk-policy/2) carries no gait joints or randomisation ranges: evaluation falls back to the training
defaults' joints and to the run's config.yaml beside the file, or the training defaults, and says so
(`fallback_notice`).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml

from hiwalk.eval.errors import EvalError
from hiwalk.observation import ObservationSpec
from hiwalk.policy import OnnxPolicy, PolicyMetadata, check_compatible, command_deadband
from hiwalk.robot import Robot
from hiwalk.train.config import ConfigError, GaitConfig, TrainConfig

if TYPE_CHECKING:
    from hiwalk.train.env import HiWalkEnv

RUN_CONFIG_FILE = "config.yaml"  # a training run's config, beside the policy when it was exported there


# ----------------------------------------------------------------------------------------------------------
# the environment a policy was trained in

def env_config(metadata: PolicyMetadata, num_envs: int, duration_s: float, randomization: dict[str, Any],
               commands: dict[str, Any] | None = None, terrain: dict[str, Any] | None = None) -> TrainConfig:
    """The training environment as the policy's metadata describes it, for `num_envs` robots, on `terrain` (a
    terrain table; None: hi.xml's plane).

    Episodes outlast `duration_s`, so the environment never times out a robot that is still being recorded.
    """
    data = {
        "env": {"num_envs": num_envs, "episode_length_s": 2.0 * duration_s, "num_threads": 1,
                "policy_rate_hz": metadata.policy_rate_hz, "action_scale": metadata.action_scale,
                "action_clip": metadata.action_clip},
        "gait": {"cycle_time": metadata.cycle_time, "standing_clock": metadata.standing_clock,
                 **{key: list(metadata.gait[key]) for key in ("left_leg", "right_leg", "arms")
                    if metadata.gait is not None}},
        # a policy file from before the deadband was trained without one
        "commands": {"standing_deadband": command_deadband(metadata).tolist(),
                     **(commands if commands is not None else metadata.commands)},
        "randomization": randomization,
        **({"terrain": terrain} if terrain is not None else {}),
    }
    try:
        cfg = TrainConfig.from_dict(data)
        cfg.observation = ObservationSpec.from_dict(metadata.observation)
        cfg.validate()
    except (ConfigError, ValueError) as exc:
        raise EvalError(f"policy metadata: {exc}") from None
    return cfg


def randomization_settings(level: str, metadata: PolicyMetadata, policy_path: Path) -> tuple[dict[str, Any], str]:
    """The randomisation table for `level`, with training's random pushes off, and where its ranges come from.

    The ranges are the policy's record's; a record without them (hiwalk-policy/2) takes them from the run's
    config.yaml when the policy was exported into its run directory, else from the training defaults.
    """
    if level == "off":
        return {"enabled": False}, "off (nominal model)"
    if metadata.randomization is not None:
        return {**metadata.randomization, "enabled": True, "push_lin_vel": 0.0, "push_ang_vel": 0.0}, \
            "policy metadata"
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


def fallback_notice(metadata: PolicyMetadata, where: str | Path, randomization_source: str) -> str | None:
    """One line saying what evaluation assumes for a record without gait joints or randomisation ranges."""
    if metadata.carries_evaluation_fields:
        return None
    return (f"{where}: a {metadata.format} record carries no gait joints or randomisation ranges: the gait is "
            f"scored on the training defaults' joints; randomisation: {randomization_source} (re-export the "
            f"checkpoint with hiwalk-export for a record that says)")


def randomization_for(level: str, metadata: PolicyMetadata, policy_path: Path, log: logging.Logger
                      ) -> tuple[dict[str, Any], str]:
    """randomization_settings for `level`; what evaluation assumes for an older record goes to `log`."""
    table, source = randomization_settings(level, metadata, policy_path)
    if notice := fallback_notice(metadata, policy_path, source):
        log.warning(notice)
    return table, source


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
    foot_height: np.ndarray | None = None   # (T, N, 2) m, the sole sites above the ground under them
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
            ground = 0.0 if self.env.terrain is None else self.env.terrain.map.ground_height(soles[..., 0:2])
            values.update(foot_height=soles[..., 2] - ground, foot_xy=soles[..., 0:2],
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
    """The training environment for `cfg` on the CPU, eager (torch.compile would not repay itself here)."""
    from hiwalk.train.env import HiWalkEnv  # MuJoCo loads here: argument errors and --help stay quick

    return HiWalkEnv(cfg, robot, device="cpu", seed=seed)
