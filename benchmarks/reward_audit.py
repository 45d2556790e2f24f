"""Where a policy's reward comes from: each reward term's rate while the robots hold a command.

    .venv/bin/python benchmarks/reward_audit.py POLICY [POLICY ...] [--command NAME=VX,VY,WZ ...]
        [--robots 20] [--seconds 8] [--config RUN/config.yaml] [--seed 7]

Each policy, for each command: `--robots` robots in the training environment its metadata describes (training
randomisation, random pushes off), the command held from the start. After the first 2 s, each term's weighted
sum over the rest of the run, per second, averaged over the robots that did not fall; beside it the velocity
achieved on the commanded axis (yaw rate if the command turns, else sideways if it side-steps, else forward)
and the falls. One table per command, a column per policy, the terms some policy earns or pays at least 0.01 a
second. The reward is today's training defaults', or the rewards section of `--config` (a run's config.yaml).

It tells which skill a run has not learned and what that skill would pay: docs/log/2026-12-18.md found with it
that fresh runs kept their swing feet on the floor, so they could walk forward but not turn or side-step.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import yaml

from hiwalk.cli_args import OneLineParser, non_negative_int, positive_int, positive_seconds
from hiwalk.deploy.commands import CommandError, FixedCommand
from hiwalk.eval.errors import EvalError
from hiwalk.eval.rollout import env_config, hold_commands, load_policy, make_env, randomization_settings, rollout
from hiwalk.policy import PolicyFileError, PolicyMismatchError
from hiwalk.robot import DEFAULT_ROBOT_DIR, Robot, RobotConfigError, load_robot
from hiwalk.train.config import ConfigError, TrainConfig

SETTLE_S = 2.0
SHOWN_RATE = 0.01   # per second: smaller terms are left out of the tables
COMMANDS = {"turn left": (0.0, 0.0, 0.8), "turn right": (0.0, 0.0, -0.8), "step left": (0.0, 0.3, 0.0),
            "forward": (0.4, 0.0, 0.0), "forward, turn left": (0.4, 0.0, 0.8), "stand": (0.0, 0.0, 0.0)}
USER_ERRORS = (ConfigError, EvalError, PolicyFileError, PolicyMismatchError, RobotConfigError)


@dataclass
class Audit:
    """One policy under one held command."""

    rates: dict[str, float]     # term -> weighted reward per second
    achieved: float             # on the commanded axis: rad/s turning, else m/s
    falls: int

    @property
    def total(self) -> float:
        return sum(self.rates.values())


def audit(policy_path: Path, command: Sequence[float], robot: Robot, robots: int, seconds: float, seed: int,
          rewards: dict | None = None) -> Audit:
    """Run `robots` robots of `policy_path` for `seconds` under `command` and measure each term's rate."""
    policy = load_policy(policy_path, robot, robots)
    randomization, _ = randomization_settings("train", policy.metadata, policy_path)
    cfg = env_config(policy.metadata, robots, seconds, randomization)
    if rewards is not None:
        cfg = TrainConfig.from_dict({**cfg.to_dict(), "rewards": rewards})
    env = make_env(cfg, robot, seed)
    steps = round(seconds / env.policy_dt)
    settle = min(round(SETTLE_S / env.policy_dt), steps - 1)
    held = np.tile(np.asarray(command, dtype=np.float32), (robots, 1))
    hold = hold_commands(env, lambda k: held)
    at_settle: dict[str, torch.Tensor] = {}

    def before_step(k: int, alive: np.ndarray) -> None:
        hold(k, alive)
        if k == settle:
            at_settle.update(env.rewards.running_sums())

    run = rollout(env, policy, steps, before_step=before_step)
    upright = torch.from_numpy(~run.fell)
    measured_s = (steps - settle) * env.policy_dt
    rates = {name: float((total - at_settle[name])[upright].mean()) / measured_s if upright.any() else float("nan")
             for name, total in env.rewards.running_sums().items()}
    axis = run.yaw_rate if command[2] else run.vy if command[1] else run.vx
    return Audit(rates, float(axis[settle:][run.valid[settle:]].mean()), int(run.fell.sum()))


def tables(audits: dict[tuple[str, str], Audit], policies: Sequence[str], commands: Sequence[str]) -> str:
    """One markdown table per command: a row per term shown, a column per policy."""
    out = []
    for command in commands:
        column = [audits[policy, command] for policy in policies]
        terms = [t for t in column[0].rates if any(abs(a.rates.get(t, 0.0)) >= SHOWN_RATE for a in column)]
        out += [f"\n{command}: reward per second", "", "| term | " + " | ".join(policies) + " |",
                "|---|" + "---|" * len(policies)]
        out += [f"| {t} | " + " | ".join(f"{a.rates.get(t, 0.0):.3f}" for a in column) + " |" for t in terms]
        out.append("| **total** | " + " | ".join(f"**{a.total:.3f}**" for a in column) + " |")
        out.append("| achieved | " + " | ".join(f"{a.achieved:+.3f}" for a in column) + " |")
        out.append("| falls | " + " | ".join(str(a.falls) for a in column) + " |")
    return "\n".join(out)


def _command(text: str) -> tuple[str, tuple[float, float, float]]:
    """NAME=VX,VY,WZ -> (NAME, (vx, vy, wz)), the values read as hiwalk-deploy reads `--command vx,vy,wz`."""
    name, _, values = text.partition("=")
    try:
        if not name:
            raise CommandError(text)
        vx, vy, wz = FixedCommand.parse(values).command(0.0)
    except CommandError:
        raise argparse.ArgumentTypeError(f"expected NAME=VX,VY,WZ (m/s, m/s, rad/s), got {text!r}") from None
    return name, (float(vx), float(vy), float(wz))


def column_names(paths: Sequence[Path]) -> list[str]:
    """The policies' file stems, or their whole paths where two stems are the same."""
    stems = [p.stem for p in paths]
    return [stem if stems.count(stem) == 1 else str(path) for stem, path in zip(stems, paths, strict=True)]


def main(argv: list[str] | None = None) -> int:
    parser = OneLineParser(description=__doc__.split("\n")[0])
    parser.add_argument("policies", type=Path, nargs="+", help="exported policies (.onnx)")
    parser.add_argument("--command", dest="commands", action="append", metavar="NAME=VX,VY,WZ",
                        type=_command,
                        help="a held command, e.g. 'turn=0,0,0.8' (repeatable; default: "
                             + "; ".join(f"{n} {v}" for n, v in COMMANDS.items()) + ")")
    parser.add_argument("--robots", type=positive_int, default=20, help="robots per run (default 20)")
    parser.add_argument("--seconds", type=positive_seconds, default=8.0, help="run length (default 8; the first "
                        f"{SETTLE_S:g} s are not counted)")
    parser.add_argument("--config", type=Path, help="take the reward from this training config.yaml")
    parser.add_argument("--seed", type=non_negative_int, default=7, help="the environment's seed (default 7)")
    parser.add_argument("--robot", type=Path, default=DEFAULT_ROBOT_DIR, help="robot description directory")
    args = parser.parse_args(argv)
    if args.seconds <= SETTLE_S:
        parser.error(f"argument --seconds: expected more than {SETTLE_S:g} s (the settling time), got {args.seconds:g}")
    commands = dict(args.commands) if args.commands else COMMANDS
    try:
        rewards = None
        if args.config is not None:
            try:
                rewards = yaml.safe_load(args.config.read_text())["rewards"]
            except (OSError, yaml.YAMLError, KeyError, TypeError) as exc:
                raise ConfigError(f"{args.config}: not a training config with a rewards section ({exc})") from None
        robot = load_robot(args.robot)
        names = column_names(args.policies)
        audits = {}
        for path, name in zip(args.policies, names, strict=True):
            for label, command in commands.items():
                audits[name, label] = found = audit(path, command, robot, args.robots, args.seconds, args.seed,
                                                    rewards)
                print(f"{name}, {label}: achieved {found.achieved:+.3f}, {found.falls} falls, "
                      f"{found.total:.3f} a second", file=sys.stderr, flush=True)
        print(tables(audits, names, list(commands)))
    except USER_ERRORS as exc:
        parser.exit(2, f"reward_audit: {exc}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
