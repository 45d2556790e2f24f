"""The learning curve of one training run against wall-clock time: mean reward and mean episode length.

    .venv/bin/python benchmarks/training_curve.py runs/walk_lstm [--output curve.png]

Training time is the running sum of each iteration's collection and learning time (rsl-rl's Perf tags), so
pauses between resumed sessions do not count. Prints when the run first reached a given mean episode length.
"""

from __future__ import annotations

import argparse
import csv
import sys
from collections import defaultdict
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

TAGS = ("Train/mean_reward", "Train/mean_episode_length", "Perf/collection_time", "Perf/learning_time")
EPISODE_MARKS_S = (5.0, 10.0, 15.0, 18.0)


def read_series(metrics_csv: Path) -> dict[str, np.ndarray]:
    """Per-iteration arrays of TAGS (NaN where an iteration lacks a tag), plus 'iteration'."""
    values: dict[str, dict[int, float]] = defaultdict(dict)
    with metrics_csv.open(newline="") as file:
        for row in csv.DictReader(file):
            if row["tag"] in TAGS:
                values[row["tag"]][int(row["iteration"])] = float(row["value"])
    iterations = np.array(sorted(values["Perf/collection_time"]))
    series = {tag: np.array([values[tag].get(int(i), np.nan) for i in iterations]) for tag in TAGS}
    series["iteration"] = iterations
    return series


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("run", type=Path)
    parser.add_argument("--output", type=Path, help="PNG (default RUN/curve.png)")
    parser.add_argument("--policy-rate", type=float, default=50.0, help="policy steps per second")
    args = parser.parse_args(argv)
    metrics = args.run / "metrics.csv"
    if not metrics.is_file():
        parser.exit(2, f"training_curve: {metrics}: no such file (expected a hiwalk-train run folder)\n")
    series = read_series(metrics)
    hours = np.cumsum(series["Perf/collection_time"] + series["Perf/learning_time"]) / 3600.0
    episode_s = series["Train/mean_episode_length"] / args.policy_rate
    for mark in EPISODE_MARKS_S:
        reached = np.flatnonzero(episode_s >= mark)
        when = (f"iteration {series['iteration'][reached[0]]}, {hours[reached[0]] * 60:.0f} min"
                if reached.size else "not reached")
        print(f"mean episode >= {mark:4.1f} s: {when}")
    print(f"last: iteration {series['iteration'][-1]}, {hours[-1] * 60:.0f} min, reward "
          f"{series['Train/mean_reward'][-1]:.1f}, episode {episode_s[-1]:.1f} s")
    figure, (reward_axis, episode_axis) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    reward_axis.plot(hours, series["Train/mean_reward"])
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
