"""Command lines: `hiwalk-train` (train, resume, run in the background), `hiwalk-export` (checkpoint -> ONNX).

    hiwalk-train --preset default --arch lstm --run-name walk1 --background
    tail -f runs/walk1/train.log
    hiwalk-train --run-name walk1 --resume [--max-iterations 3000]
    hiwalk-train --init-policy policies/hi_lstm.onnx --identified identified.yaml --run-name walk_id
    hiwalk-export runs/walk1 [--checkpoint model_500.pt] [--output walk1.onnx]
    hiwalk-export --restamp old_policy.onnx [--output new_policy.onnx]

A bad argument or setting ends with one line naming it (exit code 2), never a traceback. Checkpoints are read
as data only (hiwalk.train.runner.load_checkpoint): one whose pickle would run code is refused.
"""

from __future__ import annotations

import argparse
import datetime
import functools
import logging
import os
import signal
import subprocess
import sys
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING

from hiwalk.cli_args import OneLineParser, add_verbosity, configure_logging, non_negative_int
from hiwalk.extras import missing_extra
from hiwalk.shipped import DEFAULT_ROBOT_DIR
from hiwalk.train.names import ARCHS, PRESETS

# Everything past the standard library and these light modules (the config schema, the robot description,
# torch, rsl-rl, MuJoCo) loads in the functions that use it, after the arguments: --help and a usage error take a
# fraction of a second, and a machine without them hears which extra to install.
log = logging.getLogger("hiwalk.train.cli")  # by name: the module also runs as __main__
if TYPE_CHECKING:
    from rsl_rl.env import VecEnv

    from hiwalk.robot import Robot
    from hiwalk.train.config import TrainConfig

LOG_FILE = "train.log"


def _user_errors() -> tuple[type[Exception], ...]:
    """What a user's mistake raises (a setting, the robot description, a policy or checkpoint file)."""
    from hiwalk.policy import PolicyFileError
    from hiwalk.robot import RobotConfigError
    from hiwalk.train.config import ConfigError
    from hiwalk.train.errors import CheckpointError

    return ConfigError, RobotConfigError, PolicyFileError, CheckpointError


def _train_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="hiwalk-train", description="Train the walking policy with PPO.")
    parser.add_argument("--preset", choices=PRESETS, help="starting config (default: default)")
    parser.add_argument("--arch", choices=ARCHS, help="network family (default: the preset's, lstm)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config value, e.g. --set env.num_envs=256 (repeatable)")
    parser.add_argument("--list-config", action="store_true",
                        help="list every config setting of the preset (--preset, --set applied) with its type "
                             "and meaning, then exit")
    parser.add_argument("--logger", choices=("tensorboard", "csv", "wandb"),
                        help="metrics beside metrics.csv: tensorboard, none (csv) or Weights & Biases, "
                             "hiwalk[wandb] (default: the config's, tensorboard)")
    parser.add_argument("--run-name", help="runs/NAME holds the run (default: <preset>_<arch>_<time>)")
    parser.add_argument("--runs-dir", type=Path, default=Path("runs"), help="where runs live (default: runs)")
    parser.add_argument("--resume", action="store_true",
                        help="continue runs/NAME from its latest checkpoint with its config.yaml")
    parser.add_argument("--max-iterations", type=int, help="train until this iteration (whole run, resumes "
                                                           "included)")
    parser.add_argument("--robot", type=Path, default=DEFAULT_ROBOT_DIR, help="robot description directory")
    parser.add_argument("--identified", type=Path, metavar="FILE",
                        help="hiwalk-sysid's identified.yaml: the motor randomisation's centres (docs/sysid.md)")
    parser.add_argument("--init-policy", type=Path, metavar="FILE",
                        help="a new run whose actor starts from this ONNX policy (its network, observation "
                             "layout and robot description must be the config's); the fresh critic learns "
                             "alone for init.critic_warmup_iterations first (docs/training.md)")
    parser.add_argument("--backend", choices=("mujoco_batch", "warp"),
                        help="physics: MuJoCo's CPU batch or MuJoCo Warp, hiwalk[gpu] (default: the config's, "
                             "mujoco_batch)")
    parser.add_argument("--device", help="torch (and Warp) device: cpu or cuda:N (default: the config's, cpu)")
    parser.add_argument("--torch-threads", type=non_negative_int, default=0,
                        help="torch intra-op threads (default 0: every core, down to half of them once other "
                             "processes slow the learner)")
    parser.add_argument("--background", action="store_true",
                        help="detach: train in a new session, output to runs/NAME/train.log")
    parser.add_argument("--eager", action="store_true",
                        help="skip torch.compile of the environment's tensor code: starts at once, steps slower")
    add_verbosity(parser)
    return parser


def main(argv: list[str] | None = None) -> int:
    """hiwalk-train: train, resume or list the config; --background detaches into runs/NAME/train.log."""
    parser = _train_parser()
    args = parser.parse_args(argv)
    configure_logging(args.log_level)
    if args.list_config:
        return _list_config(parser, args)
    if missing := missing_extra("gpu" if args.backend == "warp" else "train"):
        parser.exit(2, f"hiwalk-train: error: {missing}\n")
    from hiwalk.robot import load_robot
    from hiwalk.train.runner import POLICY_FILE, train
    from hiwalk.train.threads import learner_threads

    user_errors = _user_errors()
    try:
        robot = load_robot(args.robot)
        cfg, run_dir = _resolve_run(args, robot)
    except user_errors as exc:
        parser.exit(2, f"hiwalk-train: error: {exc}\n")
    if args.background:
        return _spawn_background(argv if argv is not None else sys.argv[1:], run_dir)
    threads = learner_threads(args.torch_threads)
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        if not args.eager:
            log.info(f"[{run_dir.name}] compiling the environment's tensor code with torch.compile (a minute or "
                  "two the first time on this machine, seconds once cached; --eager skips it)")
        train(cfg, robot, run_dir, functools.partial(_make_env, compiled=not args.eager), resume=args.resume,
              threads=threads)
    except user_errors as exc:
        parser.exit(2, f"hiwalk-train: error: {exc}\n")
    except KeyboardInterrupt:
        return 130
    log.info(f"[{run_dir.name}] done: {run_dir / POLICY_FILE}")
    return 0


def _resolve_run(args: argparse.Namespace, robot: Robot) -> tuple[TrainConfig, Path]:
    """The config and run directory, checked before anything is written or spawned."""
    from hiwalk.train.config import ConfigError, apply_overrides, preset
    from hiwalk.train.runner import CONFIG_FILE, build_train_cfg, check_run_dir, distributed_rank, load_config

    rank, world_size = distributed_rank()

    if args.max_iterations is not None and args.max_iterations < 1:
        raise ConfigError(f"--max-iterations: expected an integer >= 1, got {args.max_iterations}")
    if args.resume:
        if not args.run_name:
            raise ConfigError("--resume: name the run to continue with --run-name")
        if args.preset or args.arch or args.overrides:
            raise ConfigError(f"--resume continues with {args.runs_dir / args.run_name / CONFIG_FILE}; "
                              "--preset, --arch and --set apply to new runs only")
        run_dir = args.runs_dir / args.run_name
        check_run_dir(run_dir, resume=True)
        cfg = load_config(run_dir)
    else:
        name = args.preset or "default"
        cfg = preset(name)
        arch = args.arch or cfg.model.arch
        cfg = apply_overrides(cfg, [f"model.arch={arch}", *args.overrides])
        stamp = datetime.datetime.now().strftime("%Y%m%d_%H%M%S")
        run_dir = args.runs_dir / (args.run_name or f"{name}_{arch}_{stamp}")
        if rank == 0:   # under torchrun the others start while rank 0 creates it
            check_run_dir(run_dir, resume=False)
    if args.max_iterations is not None:
        cfg = apply_overrides(cfg, [f"runner.max_iterations={args.max_iterations}"])
    if args.backend is not None:
        cfg = apply_overrides(cfg, [f"env.backend={args.backend}"])
    if args.device is not None:
        cfg = apply_overrides(cfg, [f"runner.device={args.device}"])
    if args.logger is not None:
        cfg = apply_overrides(cfg, [f"runner.logger={args.logger}"])
    if args.identified is not None:
        from hiwalk.train.identified import read_identified, with_identified

        if args.resume:
            raise ConfigError(f"--identified applies to new runs: {run_dir} keeps the centres it started with")
        cfg = with_identified(cfg, read_identified(args.identified, robot), robot)
    if args.init_policy is not None:
        from hiwalk.train.init_policy import read_init_policy, with_init_policy

        if args.resume:
            raise ConfigError(f"--init-policy applies to new runs: {run_dir} continues from its checkpoint")
        cfg = with_init_policy(cfg, read_init_policy(args.init_policy, cfg, robot))
    if world_size > 1 and cfg.runner.device.startswith("cuda"):
        # torchrun: each process its own GPU, as rsl-rl's multi-GPU training expects
        cfg = apply_overrides(cfg, [f"runner.device=cuda:{os.getenv('LOCAL_RANK', '0')}"])
    build_train_cfg(cfg, robot)  # refuses model/batch settings that cannot be built, before the run starts
    return cfg, run_dir


def _list_config(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    """The settings a new run would start from; needs neither torch nor MuJoCo."""
    from hiwalk.train.config import ConfigError, apply_overrides, list_config, preset

    try:
        cfg = apply_overrides(preset(args.preset or "default"), args.overrides)
    except ConfigError as exc:
        parser.exit(2, f"hiwalk-train: error: {exc}\n")
    log.info(f"# hiwalk-train --preset {args.preset or 'default'}: each setting as `--set KEY=VALUE` takes it, "
          "(its type), its meaning")
    log.info("\n".join(list_config(cfg)))
    return 0


def _spawn_background(argv: list[str], run_dir: Path) -> int:
    run_dir.mkdir(parents=True, exist_ok=True)
    child_args = [a for a in argv if a != "--background"]
    if "--run-name" not in child_args and not any(a.startswith("--run-name=") for a in child_args):
        child_args += ["--run-name", run_dir.name]
    with (run_dir / LOG_FILE).open("a") as output:
        process = subprocess.Popen([sys.executable, "-m", "hiwalk.train.cli", *child_args], stdout=output,
                                   stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True)
    log.info(f"hiwalk-train: training in the background, pid {process.pid}\n"
             f"  follow:  tail -f {run_dir / LOG_FILE}\n"
             f"  stop:    kill {process.pid}   (saves a checkpoint first)\n"
             f"  resume:  hiwalk-train --run-name {run_dir.name} --runs-dir {run_dir.parent} --resume")
    return 0


def _interrupt(signum: int, frame: FrameType | None) -> None:
    raise KeyboardInterrupt


def _make_env(cfg: TrainConfig, robot: Robot, seed: int, compiled: bool = True) -> VecEnv:
    from hiwalk.train.env import HiWalkEnv  # here, so that argument errors and --help skip loading MuJoCo

    return HiWalkEnv(cfg, robot, device=cfg.runner.device, seed=seed, compiled=compiled)


def export_main(argv: list[str] | None = None) -> int:
    """hiwalk-export: a run's checkpoint to ONNX (parity-checked), or --restamp an older policy file."""
    parser = OneLineParser(prog="hiwalk-export", description="Export a checkpoint to ONNX.")
    parser.add_argument("run", type=Path, nargs="?", help="the run directory (runs/NAME)")
    parser.add_argument("--checkpoint", help="model_<it>.pt in the run (default: the latest)")
    parser.add_argument("--output", type=Path, help="the .onnx file (default: beside the checkpoint; with "
                                                    "--restamp: the file itself)")
    parser.add_argument("--robot", type=Path, default=DEFAULT_ROBOT_DIR, help="robot description directory")
    parser.add_argument("--restamp", type=Path, metavar="FILE",
                        help="rewrite an older policy file's metadata in today's format with its network digest, "
                             "the network unchanged (this vouches for the network: only for files you trust)")
    add_verbosity(parser)
    args = parser.parse_args(argv)
    configure_logging(args.log_level)
    if (args.restamp is None) == (args.run is None) or (args.restamp is not None and args.checkpoint):
        parser.exit(2, "hiwalk-export: error: expected a run directory, or --restamp FILE (without "
                       "--checkpoint)\n")
    if args.restamp is not None:
        return _restamp(parser, args.restamp, args.output or args.restamp)
    if missing := missing_extra("train"):
        parser.exit(2, f"hiwalk-export: error: {missing}\n")
    from hiwalk.robot import load_robot
    from hiwalk.train.checkpoint_export import EXPORT_ERRORS, export_checkpoint, pick_checkpoint

    try:
        robot = load_robot(args.robot)
        checkpoint = pick_checkpoint(args.run, args.checkpoint)
        output = args.output or checkpoint.with_suffix(".onnx")
        metadata = export_checkpoint(args.run, checkpoint, output, robot)
    except EXPORT_ERRORS as exc:
        parser.exit(2, f"hiwalk-export: error: {exc}\n")
    log.info(f"{output}: {metadata.arch} policy, iteration {metadata.iteration}, {metadata.obs_dim} -> "
          f"{metadata.action_dim}, parity checked")
    return 0


def _restamp(parser: argparse.ArgumentParser, source: Path, target: Path) -> int:
    from hiwalk.policy import PolicyFileError
    from hiwalk.policy_file import restamp

    try:
        metadata = restamp(source, target)
    except (PolicyFileError, OSError) as exc:
        parser.exit(2, f"hiwalk-export: error: {exc}\n")
    log.info(f"{target}: {metadata.format}, network sha256 {metadata.network_sha256}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
