"""hiwalk-eval: score an exported policy in batched simulation, or a deploy run folder, against the floors.

    hiwalk-eval POLICY [--episodes N] [--seconds S] [--seed K] [--randomization train|off] [--output DIR]
    hiwalk-eval --run RUN_FOLDER [--output DIR]

Prints a table (metric, value, floor, pass) and writes DIR/eval.json and PNG plots (default DIR: beside the
policy, <policy stem>_eval/; for a run, RUN_FOLDER/eval/). Exit 0 when the evaluation ran, whatever it found;
2 on bad input (one line naming the file or option).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only; no display needed

import matplotlib.pyplot as plt
import numpy as np

from hiwalk.cli_args import OneLineParser, finite_speed, non_negative_int, positive_int, positive_seconds
from hiwalk.deploy.telemetry import RunFolderError, read_run
from hiwalk.eval.suite import (
    FLOORS,
    RANDOMIZATION_LEVELS,
    EvalConfig,
    EvalError,
    EvalReport,
    evaluate,
    evaluate_run,
)
from hiwalk.policy import PolicyFileError, PolicyMismatchError
from hiwalk.robot import DEFAULT_ROBOT_DIR, RobotConfigError, load_robot

USER_ERRORS = (EvalError, PolicyFileError, PolicyMismatchError, RobotConfigError, RunFolderError)
REPORT_FILE = "eval.json"
GAIT_CYCLES_SHOWN = 4
PASS_COLOUR, FAIL_COLOUR, FLOOR_COLOUR = "#4c9a4c", "#c84c4c", "#dcefdc"


# ----------------------------------------------------------------------------------------------------------
# output

def format_table(report: EvalReport) -> str:
    """The metrics as a text table: metric, value, floor, pass (metrics without a floor show '-')."""
    floors = {name: (floor, passed) for name, _, floor, passed in report.floors()}
    rows = [("metric", "value", "floor", "pass")]
    for name, value in report.metrics.items():
        floor, passed = floors.get(name, ("-", None))
        verdict = "-" if passed is None else "PASS" if passed else "FAIL"
        rows.append((name, f"{value:.4g}" if np.isfinite(value) else "n/a", floor, verdict))
    widths = [max(len(row[i]) for row in rows) for i in range(4)]
    lines = ["  ".join(cell.ljust(width) for cell, width in zip(row, widths, strict=True)).rstrip()
             for row in rows]
    lines.insert(1, "  ".join("-" * width for width in widths))
    verdict = "all floors passed" if report.passed else \
        f"{sum(not p for *_, p in report.floors())} of {len(report.floors())} floors failed"
    return "\n".join([*lines, verdict])


def write_report(report: EvalReport, directory: Path) -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / REPORT_FILE
    partial = directory / f".{REPORT_FILE}.partial"  # whole or not at all: a reader never sees half a report
    partial.write_text(json.dumps(report.to_dict(), indent=2) + "\n")
    os.replace(partial, path)
    return path


def write_plots(report: EvalReport, directory: Path) -> list[Path]:
    """arm_leg.png (shoulder vs opposite hip over a few gait cycles), tracking.png (velocity vs command),
    floors.png (each metric against its floor); a plot without data is left out."""
    directory.mkdir(parents=True, exist_ok=True)
    traces, written = report.traces, []

    def save(figure: plt.Figure, name: str) -> None:
        figure.tight_layout()
        figure.savefig(directory / name, dpi=90)
        plt.close(figure)
        written.append(directory / name)

    if traces.gait_time is not None and traces.gait_time.size:
        # a few gait cycles: the pattern is visible, the samples are not a blur
        shown = traces.gait_time < traces.gait_time[0] + GAIT_CYCLES_SHOWN * traces.gait_cycle_s
        figure, axes = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
        for axis, side, arm, leg in zip(axes, ("left", "right"), (0, 1), (1, 0), strict=True):
            r = report.metrics.get(f"arm_leg_correlation_{side}", math.nan)
            axis.plot(traces.gait_time[shown], np.degrees(traces.shoulder_pitch[shown, arm]),
                      label=f"{side} shoulder pitch")
            axis.plot(traces.gait_time[shown], np.degrees(traces.hip_pitch[shown, leg]),
                      label=f"{'right' if side == 'left' else 'left'} hip pitch")
            axis.set_ylabel("deg (negative: forward)")
            axis.set_title(f"{side} arm vs opposite thigh: r = {r:.2f}", fontsize=10)
            axis.legend(fontsize=8)
        axes[-1].set_xlabel("time (s)")
        save(figure, "arm_leg.png")

    if traces.tracking:
        figure, axes = plt.subplots(len(traces.tracking), 1, figsize=(9, 2.6 * len(traces.tracking)),
                                    sharex=True, squeeze=False)
        for axis, (name, (actual, command)) in zip(axes[:, 0], traces.tracking.items(), strict=True):
            axis.plot(traces.tracking_time, command, label="command", lw=1.2)
            axis.plot(traces.tracking_time, actual, label="measured", lw=0.9)
            axis.set_ylabel(name)
            axis.legend(fontsize=8)
        axes[-1, 0].set_xlabel("time (s)")
        axes[0, 0].set_title("velocity tracking of one robot (gaps: after a fall, or not walking)", fontsize=10)
        save(figure, "tracking.png")

    rows = report.floors()
    if rows:
        figure, axes = plt.subplots(len(rows), 1, figsize=(7, 0.75 * len(rows) + 0.6), squeeze=False)
        for axis, (name, value, floor, passed) in zip(axes[:, 0], rows, strict=True):
            low, high = FLOORS[name]
            shown = value if np.isfinite(value) else 0.0
            span = [x for x in (low, high, shown, 0.0) if x is not None]
            left, right = min(span), max(span)
            pad = 0.15 * (right - left or 1.0)
            axis.axvspan(left - pad if low is None else low, right + pad if high is None else high,
                         color=FLOOR_COLOUR)
            axis.barh([0], [shown], color=PASS_COLOUR if passed else FAIL_COLOUR, height=0.6)
            axis.set_xlim(left - pad, right + pad)
            axis.set_yticks([])
            axis.set_ylabel(name, rotation=0, ha="right", va="center", fontsize=8)
            axis.tick_params(axis="x", labelsize=7)
            axis.text(1.01, 0.5, f"{value:.3g}  ({floor})" if np.isfinite(value) else f"n/a  ({floor})",
                      transform=axis.transAxes, va="center", fontsize=8)
        axes[0, 0].set_title("metrics (bar) against their floors (green: the passing range)", fontsize=10)
        save(figure, "floors.png")
    return written


# ----------------------------------------------------------------------------------------------------------
# the command

def parser() -> OneLineParser:
    p = OneLineParser(prog="hiwalk-eval", description=__doc__.split("\n")[0].split(": ", 1)[1],
                      formatter_class=argparse.RawDescriptionHelpFormatter,
                      epilog="\n".join(__doc__.split("\n")[1:]))
    p.add_argument("policy", nargs="?", type=Path, help="an exported ONNX policy")
    p.add_argument("--run", type=Path, metavar="RUN_FOLDER", help="score a deploy run folder instead")
    defaults = EvalConfig()
    p.add_argument("--episodes", type=positive_int, default=defaults.episodes,
                   help=f"robots per trial, run as one batch (default {defaults.episodes})")
    p.add_argument("--seconds", type=positive_seconds, default=defaults.episode_s,
                   help=f"length of the random-command and coordination trials (default {defaults.episode_s:g})")
    p.add_argument("--seed", type=non_negative_int, default=defaults.seed,
                   help=f"seed of the trials (default {defaults.seed}, held out from training's)")
    p.add_argument("--randomization", choices=RANDOMIZATION_LEVELS, default=defaults.randomization,
                   help="train: the training ranges; off: the nominal robot (default train)")
    p.add_argument("--push-speed", type=finite_speed, default=defaults.push_speed,
                   help=f"push trial: m/s added to the base (default {defaults.push_speed:g})")
    p.add_argument("--walk-speed", type=finite_speed, default=defaults.walk_speed,
                   help=f"coordination trial: forward command in m/s (default {defaults.walk_speed:g})")
    p.add_argument("--output", type=Path, metavar="DIR", help="where eval.json and the plots go")
    p.add_argument("--robot", type=Path, default=DEFAULT_ROBOT_DIR, help="robot description directory")
    return p


def main(argv: list[str] | None = None) -> int:
    p = parser()
    args = p.parse_args(argv)
    if (args.policy is None) == (args.run is None):
        p.error("give either POLICY (an .onnx file) or --run RUN_FOLDER")
    try:
        if args.run is not None:
            read_run(args.run)  # every file whole and each cycle field as wide as meta.json says, first
            report = evaluate_run(args.run)
            output = args.output or args.run / "eval"
        else:
            cfg = EvalConfig(episodes=args.episodes, episode_s=args.seconds, seed=args.seed,
                             randomization=args.randomization, push_speed=args.push_speed,
                             walk_speed=args.walk_speed)
            report = evaluate(args.policy, cfg, load_robot(args.robot))
            output = args.output or args.policy.with_name(f"{args.policy.stem}_eval")
    except USER_ERRORS as exc:
        p.exit(2, f"hiwalk-eval: error: {exc}\n")
    try:
        written = [write_report(report, output), *write_plots(report, output)]
    except OSError as exc:
        p.exit(2, f"hiwalk-eval: error: --output {output}: cannot write there ({exc.strerror or exc})\n")
    print(format_table(report))
    print("\n".join(str(path) for path in written))
    return 0


if __name__ == "__main__":
    sys.exit(main())
