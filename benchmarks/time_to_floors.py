"""Time to the floors: a training run's checkpoints scored as hiwalk-eval scores them, against training time.

    .venv/bin/python benchmarks/time_to_floors.py runs/headline_lstm [--every 100] [--from 500] [--episodes 100]
    .venv/bin/python benchmarks/time_to_floors.py runs/headline_lstm --checkpoints 1100,1200 --stop-at-pass

Each chosen checkpoint is exported to RUN/floors/model_<it>.onnx and evaluated like `hiwalk-eval` (its held-out
seed, randomisation at the training ranges, 100 robots per trial). One row per checkpoint: iteration, training
time (collection plus learning, as training_curve.py counts it), the floor metrics and the floors it fails; then
the first checkpoint that passes them all. Scores are kept in RUN/floors/scores.json under the settings they were
made with, so a re-run evaluates only what it has not scored with the same settings and can follow a run that is
still training.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from hiwalk.cli_args import non_negative_int, positive_int
from hiwalk.eval.errors import EvalError
from hiwalk.eval.trials import EvalConfig, EvalReport, evaluate
from hiwalk.policy import PolicyFileError, PolicyMismatchError
from hiwalk.robot import DEFAULT_ROBOT_DIR, RobotConfigError, load_robot
from hiwalk.train.checkpoint_export import export_checkpoint
from hiwalk.train.config import ConfigError
from hiwalk.train.export import ExportParityError
from hiwalk.train.runner import checkpoints, read_metrics, training_seconds

SCORES_FILE = "scores.json"
USER_ERRORS = (ConfigError, EvalError, ExportParityError, PolicyFileError, PolicyMismatchError, RobotConfigError)
# the table's columns: heading, name in "floors failed", the metrics shown (left / right share a column), format
COLUMNS: tuple[tuple[str, str, tuple[str, ...], str], ...] = (
    ("falls", "falls", ("fall_rate",), "{:.0%}"),
    ("vx err (m/s)", "vx", ("vx_tracking_error",), "{:.3f}"),
    ("yaw err (rad/s)", "yaw", ("yaw_rate_tracking_error",), "{:.3f}"),
    ("push survival", "push", ("push_survival",), "{:.0%}"),
    ("corr L / R", "corr", ("arm_leg_correlation_left", "arm_leg_correlation_right"), "{:.2f}"),
    ("swing L / R (deg)", "swing", ("swing_amplitude_deg_left", "swing_amplitude_deg_right"), "{:.1f}"),
    ("symmetry (%)", "symmetry", ("gait_symmetry_index",), "{:.1f}"),
    ("grid err vx / vy / yaw", "grid", ("grid_vx_error", "grid_vy_error", "grid_yaw_rate_error"), "{:.3f}"),
    ("stop / start (s)", "stand", ("stop_s", "start_s"), "{:.1f}"),
    ("both feet down", "stand", ("stand_double_support",), "{:.0%}"),
)
SHORT_NAMES = {metric: short for _, short, metrics, _ in COLUMNS for metric in metrics}

Scorer = Callable[[int, Path], dict[str, float]]  # (iteration, checkpoint) -> metrics


def choose(found: Sequence[int], every: int, start: int, listed: Sequence[int] | None) -> list[int]:
    """The iterations to score: those listed, or every `every`-th from `start` on, and the newest."""
    if listed is not None:
        missing = sorted(set(listed) - set(found))
        if missing:
            latest = ", ".join(f"model_{it}.pt" for it in found[-3:]) or "none"
            raise ConfigError(f"--checkpoints: no model_{missing[0]}.pt in the run (latest: {latest})")
        return sorted(set(listed))
    chosen = [it for it in found if it >= start and it % every == 0]
    if found and found[-1] >= start and found[-1] not in chosen:
        chosen.append(found[-1])
    return chosen


def failed_floors(metrics: dict[str, float]) -> list[str]:
    """The floors the metrics fail, by their short names, each named once."""
    failed = [SHORT_NAMES.get(name, name) for name, _, _, passed in EvalReport("", metrics).floors() if not passed]
    return list(dict.fromkeys(failed))


class Scores:
    """RUN/floors/scores.json: metrics per iteration under each settings used (episodes, seed, robot); an
    entry holds while its checkpoint file is the one scored."""

    def __init__(self, folder: Path, settings: dict[str, object]) -> None:
        self.path = folder / SCORES_FILE
        key = " ".join(f"{name}={value}" for name, value in sorted(settings.items()))
        self.saved: dict[str, dict[str, dict]] = json.loads(self.path.read_text()) if self.path.is_file() else {}
        self.entries = self.saved.setdefault(key, {})

    def get(self, iteration: int, checkpoint: Path) -> dict[str, float] | None:
        entry = self.entries.get(str(iteration))
        if entry is None or entry["checkpoint_mtime_ns"] != checkpoint.stat().st_mtime_ns:
            return None
        return {name: math.nan if value is None else value for name, value in entry["metrics"].items()}

    def put(self, iteration: int, checkpoint: Path, metrics: dict[str, float]) -> None:
        self.entries[str(iteration)] = {
            "checkpoint_mtime_ns": checkpoint.stat().st_mtime_ns,
            "metrics": {name: value if math.isfinite(value) else None for name, value in metrics.items()}}
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.path.write_text(json.dumps(self.saved, indent=1) + "\n")


def table(rows: Sequence[tuple[int, float, dict[str, float]]]) -> str:
    """A markdown table: iteration, training time, the COLUMNS, the floors failed."""
    lines = ["| iteration | training time | " + " | ".join(heading for heading, *_ in COLUMNS) + " | floors failed |",
             "|" + "---|" * (len(COLUMNS) + 3)]
    for iteration, seconds, metrics in rows:
        cells = [" / ".join("n/a" if not math.isfinite(metrics.get(m, math.nan)) else form.format(metrics[m])
                            for m in names) for _, _, names, form in COLUMNS]
        minutes = f"{seconds / 60:.0f} min" if math.isfinite(seconds) else "n/a"
        failed = ", ".join(failed_floors(metrics)) or "none"
        lines.append(f"| {iteration} | {minutes} | " + " | ".join(cells) + f" | {failed} |")
    return "\n".join(lines)


def run(run_dir: Path, chosen: Sequence[int], scores: Scores, score: Scorer, stop_at_pass: bool,
        report: Callable[[str], None] = print) -> int | None:
    """Score the chosen checkpoints (cached ones are not scored again); the first iteration passing every floor."""
    paths = dict(checkpoints(run_dir))
    spent = training_seconds(read_metrics(run_dir))
    rows, first_pass = [], None
    for iteration in chosen:
        checkpoint = paths[iteration]
        metrics = scores.get(iteration, checkpoint)
        if metrics is None:
            metrics = score(iteration, checkpoint)
            scores.put(iteration, checkpoint, metrics)
        rows.append((iteration, spent.get(iteration, math.nan), metrics))
        if not failed_floors(metrics) and first_pass is None:
            first_pass = iteration
            if stop_at_pass:
                break
    report(table(rows))
    if first_pass is None:
        report(f"no checkpoint scored passes every floor (latest scored: {rows[-1][0] if rows else 'none'})")
    else:
        report(f"first to pass every floor: iteration {first_pass}, "
               f"{spent.get(first_pass, math.nan) / 60:.1f} min of training")
    return first_pass


def _iterations(text: str) -> list[int]:
    try:
        values = [int(part) for part in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected iterations separated by commas, got {text!r}") from None
    return values


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("run", type=Path, help="a hiwalk-train run folder")
    parser.add_argument("--every", type=positive_int, default=100, help="score every N-th checkpoint (default 100)")
    parser.add_argument("--from", dest="start", type=non_negative_int, default=1,
                        help="from this iteration on (default 1)")
    parser.add_argument("--checkpoints", type=_iterations, help="score these iterations instead, e.g. 800,900")
    parser.add_argument("--episodes", type=positive_int, default=EvalConfig.episodes,
                        help="robots per trial (default 100)")
    parser.add_argument("--seed", type=non_negative_int, default=EvalConfig.seed,
                        help="the trials' seed (default hiwalk-eval's)")
    parser.add_argument("--stop-at-pass", action="store_true", help="stop at the first checkpoint passing all")
    parser.add_argument("--robot", type=Path, default=DEFAULT_ROBOT_DIR, help="robot description directory")
    args = parser.parse_args(argv)
    try:
        robot = load_robot(args.robot)
        chosen = choose([it for it, _ in checkpoints(args.run)], args.every, args.start, args.checkpoints)
        eval_cfg = EvalConfig(episodes=args.episodes, seed=args.seed)
        folder = args.run / "floors"

        def score(iteration: int, checkpoint: Path) -> dict[str, float]:
            policy = folder / f"model_{iteration}.onnx"
            print(f"scoring iteration {iteration} ...", file=sys.stderr, flush=True)
            folder.mkdir(parents=True, exist_ok=True)
            export_checkpoint(args.run, checkpoint, policy, robot)
            return dict(evaluate(policy, eval_cfg, robot).metrics)

        scores = Scores(folder, {"episodes": args.episodes, "seed": args.seed, "robot": robot.description_hash})
        run(args.run, chosen, scores, score, args.stop_at_pass)
    except USER_ERRORS as exc:
        parser.exit(2, f"time_to_floors: {exc}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
