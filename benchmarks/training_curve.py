"""The learning curve of one training run against wall-clock time: mean reward and mean episode length.

    .venv/bin/python benchmarks/training_curve.py runs/walk_lstm [--output curve.png]

Training time is the running sum of each iteration's collection and learning time (rsl-rl's Perf tags), so
pauses between resumed sessions do not count. Prints when the run first reached a given mean episode length.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from hiwalk.train.config import ConfigError
from hiwalk.train.runner import read_metrics, training_seconds

REWARD, EPISODE_LENGTH = "Train/mean_reward", "Train/mean_episode_length"
EPISODE_MARKS_S = (5.0, 10.0, 15.0, 18.0)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("run", type=Path)
    parser.add_argument("--output", type=Path, help="PNG (default RUN/curve.png)")
    parser.add_argument("--policy-rate", type=float, default=50.0, help="policy steps per second")
    args = parser.parse_args(argv)
    try:
        metrics = read_metrics(args.run)
    except ConfigError as exc:
        parser.exit(2, f"training_curve: {exc}\n")
    spent = training_seconds(metrics)
    if not spent:
        parser.exit(2, f"training_curve: {args.run}: no iteration logged yet\n")
    iterations = np.array(list(spent))
    hours = np.array(list(spent.values())) / 3600.0

    def series(tag: str) -> np.ndarray:
        return np.array([metrics.get(tag, {}).get(int(it), np.nan) for it in iterations])

    reward, episode_s = series(REWARD), series(EPISODE_LENGTH) / args.policy_rate
    for mark in EPISODE_MARKS_S:
        reached = np.flatnonzero(episode_s >= mark)
        when = (f"iteration {iterations[reached[0]]}, {hours[reached[0]] * 60:.0f} min"
                if reached.size else "not reached")
        print(f"mean episode >= {mark:4.1f} s: {when}")
    print(f"last: iteration {iterations[-1]}, {hours[-1] * 60:.0f} min, reward "
          f"{reward[-1]:.1f}, episode {episode_s[-1]:.1f} s")
    figure, (reward_axis, episode_axis) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    reward_axis.plot(hours, reward)
    reward_axis.set_ylabel("mean episode reward")
    episode_axis.plot(hours, episode_s)
    episode_axis.set_ylabel("mean episode length (s)")
    episode_axis.set_xlabel("training time (h)")
    figure.suptitle(f"{args.run.name}: learning curve")
    figure.tight_layout()
    output = args.output or args.run / "curve.png"
    figure.savefig(output, dpi=80)
    print(output)
    return 0


if __name__ == "__main__":
    sys.exit(main())
