"""rsl-rl's OnPolicyRunner, wired for long unattended runs: a run directory that survives the session.

    runs/NAME/config.yaml       the TrainConfig (the run's single source of truth, reread on --resume)
    runs/NAME/model_<it>.pt     checkpoints every runner.save_interval iterations, at the end and on interrupt
    runs/NAME/latest.onnx       the policy of the newest checkpoint, parity-checked (hiwalk.train.export)
    runs/NAME/metrics.csv       every logged scalar: iteration, tag, value (tensorboard events beside it)
    runs/NAME/rsl_rl.log        rsl-rl's own per-iteration report (losses, reward terms)
stdout gets one flushed progress line per iteration. `model_<it>.pt` holds the state after iteration `it`,
so a resumed run continues at `it + 1`; checkpoints, exports and config.yaml are written to a side file and
renamed into place, so an interrupted write never leaves a broken file (the next start removes the side file). A
checkpoint is data, never code: it is read back (resume, export, play) through torch's weights-only unpickler,
whatever rsl-rl's own `load` does.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import datetime
import io
import logging
import os
import pickle
import re
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol, TextIO, runtime_checkable

import numpy as np
import torch
import yaml
from rsl_rl.env import VecEnv
from rsl_rl.runners import OnPolicyRunner
from rsl_rl.utils.log_writer import LogWriter
from rsl_rl.utils.logger import Logger

from hiwalk.extras import missing_extra
from hiwalk.outputs import RUN_CONFIG_FILE
from hiwalk.robot import Robot
from hiwalk.schema import read_yaml
from hiwalk.train.config import ConfigError, TrainConfig
from hiwalk.train.critic_warmup import CRITIC_WARMUP_PPO_CLASS
from hiwalk.train.errors import CheckpointError
from hiwalk.train.export import export_policy
from hiwalk.train.models import RECURRENT_CLASSES, configured_model_cfgs
from hiwalk.train.threads import LearnerThreads

log = logging.getLogger(__name__)
CONFIG_FILE = RUN_CONFIG_FILE
POLICY_FILE = "latest.onnx"
METRICS_FILE = "metrics.csv"
DETAILS_FILE = "rsl_rl.log"
_CHECKPOINT = re.compile(r"model_(\d+)\.pt")
COLLECTION_TIME, LEARNING_TIME = "Perf/collection_time", "Perf/learning_time"

Metrics = dict[str, dict[int, float]]  # tag -> iteration -> value
_UNPICKLER_REASON = re.compile(r"WeightsUnpickler error: (.*?)(?:\. |\n|$)")


@runtime_checkable
class CurriculumEnv(Protocol):
    """An environment whose curriculum state goes into the checkpoint and comes back on resume."""

    def curriculum_state(self) -> dict[str, torch.Tensor]: ...

    def load_curriculum_state(self, state: dict[str, torch.Tensor]) -> None: ...


def load_checkpoint(path: str | Path, map_location: str | None = None) -> dict[str, Any]:
    """A checkpoint's contents, read with `torch.load(weights_only=True)`: tensors and plain types only, so a
    file whose pickle would call code (`__reduce__`) is refused before anything in it runs."""
    try:
        loaded = torch.load(path, map_location=map_location, weights_only=True)
    except pickle.UnpicklingError as exc:
        found = _UNPICKLER_REASON.search(str(exc))
        reason = found.group(1) if found else "not a torch checkpoint"
        raise CheckpointError(f"{path}: refused: a checkpoint holds tensors and plain data only ({reason})") \
            from None
    except (RuntimeError, EOFError, OSError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise CheckpointError(f"{path}: not a readable checkpoint ({reason})") from None
    if not isinstance(loaded, dict) or not isinstance(loaded.get("iter"), int) \
            or not isinstance(loaded.get("infos"), dict | None):
        raise CheckpointError(f"{path}: not a checkpoint of this runner (expected a mapping with an integer "
                              "'iter' and 'infos')")
    return loaded


def build_train_cfg(cfg: TrainConfig, robot: Robot, run_name: str | None = None) -> dict[str, Any]:
    """The rsl-rl 5.5 train_cfg dict (runner keys, obs_groups, algorithm, actor, critic, logger)."""
    algorithm = cfg.algorithm
    actor, critic = configured_model_cfgs(cfg, robot)
    # Recurrent mini-batches split environments, flat ones split samples; either way every batch needs one.
    recurrent = any(part["class_name"] in RECURRENT_CLASSES for part in (actor, critic))
    units = cfg.env.num_envs if recurrent else cfg.env.num_envs * cfg.runner.num_steps_per_env
    if cfg.runner.logger == "wandb" and (missing := missing_extra("wandb")):
        raise ConfigError(f"runner.logger: wandb {missing}")
    if algorithm.num_mini_batches > units:
        what = "environments" if recurrent else "samples per iteration"
        raise ConfigError(f"algorithm.num_mini_batches: {algorithm.num_mini_batches} mini-batches need at "
                          f"least as many {what}, the run has {units}")
    return {
        "num_steps_per_env": cfg.runner.num_steps_per_env,
        "save_interval": cfg.runner.save_interval,
        "obs_groups": {"actor": ["policy"], "critic": ["critic"]},
        "algorithm": _algorithm(cfg),
        "actor": actor,
        "critic": critic,
        "logger": {"class_name": f"{__name__}:RunLogWriter",
                   "tensorboard": cfg.runner.logger == "tensorboard",
                   "wandb_project": cfg.runner.experiment_name if cfg.runner.logger == "wandb" else None},
        "run_name": run_name,
        "check_for_nan": True,
    }


def _algorithm(cfg: TrainConfig) -> dict[str, Any]:
    """rsl-rl's PPO; from a loaded actor, the PPO whose first updates train the critic alone."""
    settings = dataclasses.asdict(cfg.algorithm)
    if cfg.init.policy is None:
        return {"class_name": "PPO", **settings}
    return {"class_name": CRITIC_WARMUP_PPO_CLASS, **settings,
            "critic_warmup_updates": cfg.init.critic_warmup_iterations}


class RunLogWriter(LogWriter):
    """rsl-rl's log writer interface onto metrics.csv (always) and tensorboard or rsl-rl's W&B writer
    (optional; W&B also keeps tensorboard events, and takes the config, checkpoints and exports)."""

    def __init__(self, log_dir: str, tensorboard: bool = True, wandb_project: str | None = None) -> None:
        path = Path(log_dir) / METRICS_FILE
        fresh = not path.exists()
        if not fresh:
            _drop_cut_row(path)
        self._file = path.open("a", newline="", buffering=1)
        self._csv = csv.writer(self._file)
        if fresh:
            self._csv.writerow(["iteration", "tag", "value"])
        self._tensorboard = None
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            self._tensorboard = SummaryWriter(log_dir=log_dir, flush_secs=10)
        self._wandb: LogWriter | None = None
        if wandb_project is not None:
            from rsl_rl.utils.wandb_log_writer import WandbLogWriter

            self._wandb = WandbLogWriter(log_dir, project_name=wandb_project)

    def add_scalar(self, tag: str, scalar_value: float, global_step: int) -> None:
        value = float(scalar_value)
        self._csv.writerow([global_step, tag, f"{value:.6g}"])
        if self._tensorboard is not None:
            self._tensorboard.add_scalar(tag, value, global_step)
        if self._wandb is not None:
            self._wandb.add_scalar(tag, value, global_step)

    def store_config(self, env_cfg: dict | object, train_cfg: dict) -> None:
        if self._wandb is not None:
            import wandb

            # rsl-rl's writer takes an env config with to_dict() (HiWalkEnv's TrainConfig) or a dataclass; the
            # null env's is a plain dict, which it cannot
            settings = env_cfg.to_dict() if hasattr(env_cfg, "to_dict") else env_cfg
            wandb.config.update({"train_cfg": train_cfg, "env_cfg": settings})

    def save_model(self, model_path: str, it: int) -> None:
        # rsl-rl's save hands over the side file before HiWalkRunner.save renames it, which then hands over the
        # checkpoint itself
        if self._wandb is not None and not model_path.endswith(".partial"):
            self._wandb.save_model(model_path, it)

    def save_file(self, path: str) -> None:
        if self._wandb is not None:
            self._wandb.save_file(path)

    def stop(self) -> None:
        self._file.close()
        if self._tensorboard is not None:
            self._tensorboard.close()
        if self._wandb is not None:
            self._wandb.stop()


def _drop_cut_row(path: Path) -> None:
    """A kill mid-row leaves a row without its newline; the resumed run logs that iteration again, so the
    piece goes (appending to it would merge two rows into one bad one)."""
    with path.open("rb+") as file:
        data = file.read()
        if data and not data.endswith(b"\n"):
            file.truncate(data.rfind(b"\n") + 1)


def parse_metrics(text: str) -> Metrics:
    """metrics.csv (iteration, tag, value) by tag and iteration.

    A run killed between logging an iteration and checkpointing it logs that iteration again when resumed;
    the later row wins, as it belongs to the run that went on.
    """
    metrics: Metrics = {}
    for row in csv.DictReader(io.StringIO(text)):
        metrics.setdefault(row["tag"], {})[int(row["iteration"])] = float(row["value"])
    return metrics


def read_metrics(run_dir: Path) -> Metrics:
    """A run's metrics.csv as {tag: [(iteration, value), ...]}; a row cut short by a kill is dropped."""
    path = run_dir / METRICS_FILE
    if not path.is_file():
        raise ConfigError(f"{path}: no such file (expected a hiwalk-train run folder)")
    return parse_metrics(path.read_text())


def training_seconds(metrics: Metrics) -> dict[int, float]:
    """Seconds of training by the end of each timed iteration: collection plus learning time summed, so that
    start-up, checkpoints and pauses between resumed sessions do not count."""
    timed = sorted(metrics.get(COLLECTION_TIME, {}))
    spent = np.cumsum([metrics[COLLECTION_TIME][it] + metrics[LEARNING_TIME][it] for it in timed])
    return dict(zip(timed, spent.tolist(), strict=True))


class ProgressLogger(Logger):
    """rsl-rl's logger with its multi-line report sent to rsl_rl.log and one progress line on stdout."""

    def __init__(self, run_name: str, details: TextIO | None, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.run_name = run_name
        self.details = details
        self.iterations_logged = 0
        self.timings: list[tuple[float, float]] = []  # (collect, learn) seconds per iteration of this session
        self.threads: LearnerThreads | None = None
        self._session_start = time.monotonic()

    def log(self, it: int, start_it: int, total_it: int, collect_time: float, learn_time: float,
            **kwargs: Any) -> None:
        with contextlib.redirect_stdout(self.details) if self.details else contextlib.nullcontext():
            super().log(it=it, start_it=start_it, total_it=total_it, collect_time=collect_time,
                        learn_time=learn_time, **kwargs)
        self.iterations_logged += 1
        self.timings.append((collect_time, learn_time))
        if self.threads and (change := self.threads.observe(learn_time)):
            log.info(f"[{self.run_name}] {change}")
        steps_per_iteration = self.cfg["num_steps_per_env"] * self.num_envs
        elapsed = time.monotonic() - self._session_start
        eta = elapsed / self.iterations_logged * (total_it - it - 1)
        reward = f"{statistics.mean(self.rewbuffer):.3f}" if self.rewbuffer else "-"
        length = f"{statistics.mean(self.lenbuffer):.0f}" if self.lenbuffer else "-"
        log.info(f"[{self.run_name}] it {it + 1}/{total_it}  steps {(it + 1) * steps_per_iteration:,}  "
              f"{steps_per_iteration / (collect_time + learn_time):,.0f} steps/s "
              f"(collect {collect_time:.2f}s, learn {learn_time:.2f}s)  reward {reward}  episode {length}  "
              f"ETA {datetime.timedelta(seconds=round(eta))}")


class HiWalkRunner(OnPolicyRunner):
    """OnPolicyRunner + atomic checkpoints, an ONNX export per checkpoint and the progress logger."""

    def __init__(self, env: VecEnv, cfg: TrainConfig, robot: Robot, run_dir: Path | None,
                 run_name: str = "run") -> None:
        self.train_config = cfg
        self.robot = robot
        super().__init__(env, build_train_cfg(cfg, robot, run_name), log_dir=str(run_dir) if run_dir else None,
                         device=cfg.runner.device)
        self._details = (run_dir / DETAILS_FILE).open("a", buffering=1) if run_dir else None
        self.logger = ProgressLogger(
            run_name, self._details, log_dir=self.logger.log_dir, cfg=self.cfg, env_cfg=self.env.cfg,
            num_envs=self.env.num_envs, is_distributed=self.is_distributed,
            gpu_world_size=self.gpu_world_size, gpu_global_rank=self.gpu_global_rank, device=self.device)
        self.add_git_repo_to_log(__file__)
        self._saved_iteration: int | None = None

    @property
    def env_steps_per_iteration(self) -> int:
        return self.cfg["num_steps_per_env"] * self.env.num_envs

    def save(self, path: str, infos: dict | None = None) -> None:
        it = self.current_learning_iteration
        if it == self._saved_iteration and Path(path).exists():
            return  # rsl-rl saves the last iteration twice when it falls on the save interval
        env_steps = (it + 1) * self.env_steps_per_iteration
        infos = {**(infos or {}), "env_steps": env_steps, "description_hash": self.robot.description_hash,
                 "config": self.train_config.to_dict()}
        if isinstance(self.env, CurriculumEnv):
            infos["curriculum"] = self.env.curriculum_state()
        partial = Path(path).with_name(f".{Path(path).name}.partial")
        super().save(str(partial), infos)
        os.replace(partial, path)
        self.logger.save_model(path, it)
        export_policy(self, self.train_config, self.robot, Path(path).parent / POLICY_FILE, iteration=it,
                      env_steps=env_steps)
        self._saved_iteration = it

    def load(self, path: str, load_cfg: dict | None = None, strict: bool = True,
             map_location: str | None = None) -> dict:
        """rsl-rl's load, through `load_checkpoint` instead of its unrestricted unpickling (`weights_only=False`)."""
        loaded = load_checkpoint(path, map_location)
        try:
            load_iteration = self.alg.load(loaded, load_cfg, strict)
        except (KeyError, RuntimeError, TypeError, ValueError) as exc:
            reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise CheckpointError(f"{path}: does not fit this run's networks ({reason})") from None
        if load_iteration:
            self.current_learning_iteration = loaded["iter"]
        return loaded["infos"] or {}

    def _configure_multi_gpu(self) -> None:
        """rsl-rl's set-up of several processes (torchrun), which insists on NCCL and cuda:LOCAL_RANK; on the
        CPU the same processes join with gloo, so that several-process training can be checked without GPUs."""
        if self.device != "cpu" or distributed_rank()[1] == 1:
            super()._configure_multi_gpu()
            return
        self.gpu_global_rank, self.gpu_world_size = distributed_rank()
        self.gpu_local_rank = int(os.getenv("LOCAL_RANK", "0"))
        self.is_distributed = True
        self.cfg["multi_gpu"] = {"global_rank": self.gpu_global_rank, "local_rank": self.gpu_local_rank,
                                 "world_size": self.gpu_world_size}
        torch.distributed.init_process_group(backend="gloo", rank=self.gpu_global_rank,
                                             world_size=self.gpu_world_size)

    def resume(self, checkpoint: Path) -> None:
        """Load a checkpoint and continue with the iteration after it."""
        infos = self.load(str(checkpoint), map_location=self.device)
        self.current_learning_iteration += 1
        curriculum = infos.get("curriculum")
        if curriculum is None or not isinstance(self.env, CurriculumEnv):
            return  # checkpoints before the curriculum was kept: it starts afresh
        levels = curriculum.get("push_level") if isinstance(curriculum, dict) else None
        if not isinstance(levels, torch.Tensor) or levels.ndim != 1 or not levels.numel() \
                or not levels.is_floating_point():
            raise CheckpointError(f"{checkpoint}: infos.curriculum.push_level: expected a 1-D tensor of push "
                                  f"levels, got {type(levels).__name__}")
        state = {"push_level": levels}
        terrain_levels = curriculum.get("terrain_level")
        if terrain_levels is not None:  # a checkpoint of a run on terrain
            if not isinstance(terrain_levels, torch.Tensor) or terrain_levels.ndim != 1 \
                    or not terrain_levels.numel() or terrain_levels.is_floating_point():
                raise CheckpointError(f"{checkpoint}: infos.curriculum.terrain_level: expected a 1-D tensor of "
                                      f"terrain levels, got {type(terrain_levels).__name__}")
            state["terrain_level"] = terrain_levels
        self.env.load_curriculum_state(state)

    def close(self) -> None:
        self.logger.stop_logging_writer()
        if self._details:
            self._details.close()


def checkpoints(run_dir: Path) -> list[tuple[int, Path]]:
    """The run's checkpoints, oldest first."""
    found = [(int(m.group(1)), p) for p in run_dir.glob("model_*.pt") if (m := _CHECKPOINT.fullmatch(p.name))]
    return sorted(found)


def check_run_dir(run_dir: Path, resume: bool) -> None:
    """A new run must not land on an old one; a resumed run must exist."""
    found = checkpoints(run_dir) if run_dir.is_dir() else []
    if not resume and found:
        raise ConfigError(f"{run_dir}: already holds a run ({found[-1][1].name}); pass --resume to continue "
                          "it, or pick another --run-name")
    if resume and not (run_dir / CONFIG_FILE).is_file():
        raise ConfigError(f"{run_dir / CONFIG_FILE}: no such file (not a hiwalk run directory?)")


def write_atomically(path: Path, text: str) -> None:
    """Write `path` whole or not at all: a side file renamed into place (a kill leaves the old file, and at
    most a `.partial` that the next start removes)."""
    partial = path.with_name(f".{path.name}.partial")
    partial.write_text(text)
    os.replace(partial, path)


def remove_partials(run_dir: Path) -> list[Path]:
    """The side files of writes a kill interrupted (checkpoints, exports, config): never whole, so removed."""
    found = sorted(run_dir.glob(".*.partial")) if run_dir.is_dir() else []
    for path in found:
        path.unlink()
    return found


def save_config(cfg: TrainConfig, run_dir: Path) -> None:
    """config.yaml in the run folder, written atomically."""
    run_dir.mkdir(parents=True, exist_ok=True)
    write_atomically(run_dir / CONFIG_FILE, yaml.safe_dump(cfg.to_dict(), sort_keys=False))


def load_config(run_dir: Path) -> TrainConfig:
    """The run's config.yaml, which must be whole: every section and setting `save_config` writes. A file cut
    short would otherwise resume with defaults in place of what the run trained with."""
    path = run_dir / CONFIG_FILE
    if not path.is_file():
        raise ConfigError(f"{path}: no such file (not a hiwalk run directory?)")
    data = read_yaml(path, ConfigError)
    whole = TrainConfig().to_dict()
    for later in ("terrain", "init"):
        # a run from before the section: on the plane, from a fresh actor (their defaults)
        if isinstance(data, dict) and later not in data:
            del whole[later]
    missing = _missing_settings(data, whole)
    if missing:
        raise ConfigError(f"{path}: {missing}: missing (the file is cut short or not written by hiwalk-train; "
                          "it is left as it is)")
    try:
        return TrainConfig.from_dict(data)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


def _missing_settings(data: Any, whole: dict[str, Any]) -> str | None:
    """The first section or setting of `whole` (a complete config's dict) that `data` lacks, or None."""
    if not isinstance(data, dict):
        return "every section"
    for section, settings in whole.items():
        if not isinstance(data.get(section), dict):
            return section
        absent = [name for name in settings if name not in data[section]]
        if absent:
            return f"{section}.{absent[0]}"
    return None


def _start_from_policy(runner: HiWalkRunner, cfg: TrainConfig, robot: Robot, start: int) -> None:
    """A new run's actor from `init.policy` (the file it was checked against, by its digest); on resume the
    checkpoint holds it, and only the warm-up's iterations left are counted."""
    from hiwalk.train.init_policy import load_actor, read_init_policy

    runner.alg.critic_warmup_updates = max(0, cfg.init.critic_warmup_iterations - start)
    if start:
        return
    init = read_init_policy(Path(cfg.init.policy), cfg, robot)
    if init.sha256 != cfg.init.policy_sha256:
        raise ConfigError(f"{init.path}: sha256 {init.sha256[:16]}... is not the init.policy_sha256 the run was "
                          f"configured with ({str(cfg.init.policy_sha256)[:16]}...): the file changed")
    error = load_actor(runner.alg.get_policy(), init, cfg.init.noise_std)
    log.info(f"[{runner.logger.run_name}] actor loaded from {init.path} (iteration {init.metadata.iteration}, "
             f"actions within {error:.1g} of the file's); the critic learns alone for "
             f"{runner.alg.critic_warmup_updates} iterations")


RANK_SEED_STRIDE = 100_000   # seeds of different processes never meet those of a resumed session


def distributed_rank() -> tuple[int, int]:
    """(rank, world size) of this process in a torchrun, (0, 1) outside one."""
    return int(os.getenv("RANK", "0")), int(os.getenv("WORLD_SIZE", "1"))


def train(
    cfg: TrainConfig,
    robot: Robot,
    run_dir: Path,
    make_env: Callable[[TrainConfig, Robot, int], VecEnv],
    *,
    resume: bool = False,
    run_name: str | None = None,
    threads: LearnerThreads | None = None,
) -> HiWalkRunner:
    """Train until cfg.runner.max_iterations (counted over the whole run, resumed sessions included).

    Writes `cfg` to the run's config.yaml first. `make_env(cfg, robot, seed)` builds the environment.
    `threads`, if given, sees every iteration's learning time and may lower torch's thread count.
    Ctrl-C or SIGTERM (as KeyboardInterrupt) saves a checkpoint of the last finished iteration, then
    re-raises.
    """
    rank, _ = distributed_rank()
    if rank == 0:   # the other processes of a torchrun write nothing: rank 0 keeps the run
        check_run_dir(run_dir, resume)
        for partial in remove_partials(run_dir):
            log.info(f"[{run_name or run_dir.name}] removed {partial.name}: a write that a kill interrupted")
        save_config(cfg, run_dir)
    found = checkpoints(run_dir) if resume else []
    start = found[-1][0] + 1 if found else 0
    seed = cfg.runner.seed + start + RANK_SEED_STRIDE * rank   # each process its own robots and draws
    torch.manual_seed(seed)
    env = make_env(cfg, robot, seed)
    runner = HiWalkRunner(env, cfg, robot, run_dir if rank == 0 else None, run_name or run_dir.name)
    runner.logger.threads = threads
    if found:
        runner.resume(found[-1][1])
    if cfg.init.policy is not None:
        _start_from_policy(runner, cfg, robot, start)
    remaining = cfg.runner.max_iterations - start
    try:
        if remaining > 0:
            runner.learn(remaining, init_at_random_ep_len=True)
    except KeyboardInterrupt:
        if runner.logger.iterations_logged and rank == 0:
            it = runner.current_learning_iteration
            runner.save(str(run_dir / f"model_{it}.pt"))
            log.info(f"[{runner.logger.run_name}] interrupted: saved model_{it}.pt and {POLICY_FILE}")
        raise
    finally:
        runner.close()
        if torch.distributed.is_initialized():
            torch.distributed.destroy_process_group()
    return runner
