"""A training run's checkpoint to a parity-checked ONNX file: what `hiwalk-export` and `hiwalk-play` on a `.pt`
do, as functions.

The networks are rebuilt from the run's config.yaml on the zero-cost environment (they need observation shapes
only), the checkpoint is read as data (hiwalk.train.runner), and a checkpoint trained on another robot
description is refused before anything is written.
"""

from __future__ import annotations

import contextlib
import io
import pickle
from pathlib import Path

from hiwalk.policy_file import PolicyFileError, PolicyMetadata
from hiwalk.robot import Robot, RobotConfigError
from hiwalk.train.config import ConfigError
from hiwalk.train.errors import CheckpointError
from hiwalk.train.export import ExportParityError, export_policy
from hiwalk.train.null_env import null_env_for
from hiwalk.train.runner import HiWalkRunner, checkpoints, load_config

# What an export can refuse, each with a one-line message naming the file or the setting.
EXPORT_ERRORS = (ConfigError, RobotConfigError, PolicyFileError, CheckpointError, ExportParityError)


def pick_checkpoint(run_dir: Path, name: str | None) -> Path:
    """The run's checkpoint called `name`, or its latest when `name` is None; ConfigError if there is none."""
    found = checkpoints(run_dir)
    if name is None:
        if not found:
            raise ConfigError(f"{run_dir}: no checkpoints (model_<it>.pt) yet")
        return found[-1][1]
    path = run_dir / name
    if path not in {p for _, p in found}:
        listed = ", ".join(p.name for _, p in found[-5:]) or "none"
        raise ConfigError(f"--checkpoint: {path} is not a checkpoint of the run (latest: {listed})")
    return path


def export_checkpoint(run_dir: Path, checkpoint: Path, output: Path, robot: Robot) -> PolicyMetadata:
    """One checkpoint of a run to a parity-checked ONNX file; refused if trained on another description."""
    cfg = load_config(run_dir)
    # rsl-rl prints the networks as it builds them, which tells an export nothing.
    with contextlib.redirect_stdout(io.StringIO()):
        runner = HiWalkRunner(null_env_for(cfg, robot, num_envs=1), cfg, robot, run_dir=None)
    try:
        infos = runner.load(str(checkpoint), map_location=cfg.runner.device) or {}
    except (pickle.UnpicklingError, EOFError, RuntimeError, ValueError, KeyError) as exc:
        # torch reports a cut or foreign file as any of these, from inside its reader: the file is bad input
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise PolicyFileError(f"{checkpoint}: not a readable checkpoint ({reason})") from None
    trained_on = infos.get("description_hash")
    if trained_on is not None and trained_on != robot.description_hash:
        raise PolicyFileError(f"{checkpoint}: trained on robot description {trained_on}, {robot.directory} is "
                              f"{robot.description_hash}")
    env_steps = infos.get("env_steps", 0)
    if isinstance(env_steps, bool) or not isinstance(env_steps, int) or env_steps < 0:
        raise CheckpointError(f"{checkpoint}: infos.env_steps: expected an integer >= 0, got {env_steps!r}")
    return export_policy(runner, cfg, robot, output, iteration=runner.current_learning_iteration,
                         env_steps=env_steps)
