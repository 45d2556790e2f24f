"""hiwalk-eval: score an exported policy in batched simulation, or a deploy run folder, against the floors.

    hiwalk-eval POLICY [--episodes N] [--seconds S] [--grid-episodes N] [--grid-seconds S] [--seed K]
                [--randomization train|off] [--trials random push coordination grid standing] [--output DIR]
    hiwalk-eval --run RUN_FOLDER [--output DIR]

Prints a table (metric, value, floor, pass), the command grid and the push curve, and writes DIR/eval.json and
PNG plots (default DIR: beside the policy, <policy stem>_eval/; for a run, RUN_FOLDER/eval/). Exit 0 when the
evaluation ran, whatever it found; 2 on bad input (one line naming the file or option).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hiwalk.cli_args import OneLineParser, checked, finite_speed, non_negative_int, positive_int, positive_seconds
from hiwalk.deploy.telemetry import RunFolderError, read_run
from hiwalk.eval.suite import (
    FLOORS,
    GAIT_SETTLE_S,
    RANDOMIZATION_LEVELS,
    TRIALS,
    EvalConfig,
    EvalError,
    EvalReport,
    evaluate,
    evaluate_run,
)
from hiwalk.extras import missing_extra
from hiwalk.plotting import pyplot
from hiwalk.policy import PolicyFileError, PolicyMismatchError
from hiwalk.robot import DEFAULT_ROBOT_DIR, RobotConfigError, load_robot

if TYPE_CHECKING:
    import matplotlib.pyplot as plt

USER_ERRORS = (EvalError, PolicyFileError, PolicyMismatchError, RobotConfigError, RunFolderError)
REPORT_FILE = "eval.json"
GAIT_CYCLES_SHOWN = 4
PASS_COLOUR, FAIL_COLOUR, FLOOR_COLOUR = "#4c9a4c", "#c84c4c", "#dcefdc"


grid_seconds = checked(float, lambda v: math.isfinite(v) and v > GAIT_SETTLE_S,
                       f"a number of seconds > {GAIT_SETTLE_S:g} (the settling time)")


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


def format_grid(report: EvalReport) -> str:
    """The command grid as a text table: commanded and achieved vx, vy, yaw rate, falls, and the points whose
    errors fail a floor marked; empty when the grid did not run."""
    grid = report.details.get("grid")
    if not grid:
        return ""
    floors = [FLOORS[f"grid_{axis}_error"][1] for axis in ("vx", "vy", "yaw_rate")]
    lines = [f"command grid: {grid['robots_per_point']} robots per point, {grid['seconds']:g} s each, scored "
             f"after {grid['settle_s']:g} s; commanded -> achieved (floors {floors[0]:g} m/s, {floors[2]:g} rad/s)",
             f"{'vx':>6} {'vy':>6} {'wz':>6}   {'vx':>7} {'vy':>7} {'wz':>7}  falls"]
    for row in grid["points"]:
        achieved = ["    n/a" if a is None else f"{a:7.3f}" for a in row["achieved"]]
        failed = [e is None or e > floor for e, floor in zip(row["error"], floors, strict=True)]
        marks = ", ".join(axis for axis, bad in zip(("vx", "vy", "wz"), failed, strict=True) if bad)
        lines.append(f"{row['command'][0]:6.2f} {row['command'][1]:6.2f} {row['command'][2]:6.2f}   "
                     f"{' '.join(achieved)}  {row['falls']:>2}/{row['robots']}" + (f"  FAIL {marks}" if marks else ""))
    return "\n".join(lines)


def format_push_curve(report: EvalReport) -> str:
    push = report.details.get("push")
    if not push or "curve" not in push:
        return ""
    cells = "  ".join(f"{speed} m/s: {'n/a' if value is None or not np.isfinite(value) else f'{value:.0%}'}"
                      for speed, value in push["curve"].items())
    return f"push curve (survival, {push['robots_per_speed']} robots per speed, walking {push['command'][0]:g} m/s): " \
        + cells


def write_report(report: EvalReport, directory: Path) -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / REPORT_FILE
    partial = directory / f".{REPORT_FILE}.partial"  # whole or not at all: a reader never sees half a report
    partial.write_text(json.dumps(report.to_dict(), indent=2) + "\n")
    os.replace(partial, path)
    return path


def write_plots(report: EvalReport, directory: Path) -> list[Path]:
    """arm_leg.png (shoulder vs opposite hip over a few gait cycles), tracking.png (velocity vs command),
    grid.png (commanded vs achieved over the command grid), push_curve.png (survival vs push speed), floors.png
    (each metric against its floor); a plot without data is left out."""
    directory.mkdir(parents=True, exist_ok=True)
    traces, written = report.traces, []
    plt = pyplot()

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

    grid = report.details.get("grid")
    if grid:
        commanded = np.array([row["command"] for row in grid["points"]])
        achieved = np.array([[np.nan if a is None else a for a in row["achieved"]] for row in grid["points"]])
        figure, axes = plt.subplots(1, 3, figsize=(12, 4))
        for axis, index, name, unit in zip(axes, range(3), ("vx", "vy", "yaw rate"), ("m/s", "m/s", "rad/s"),
                                           strict=True):
            floor = FLOORS[f"grid_{('vx', 'vy', 'yaw_rate')[index]}_error"][1]
            span = np.array([min(commanded[:, index].min(), -0.1), max(commanded[:, index].max(), 0.1)])
            axis.fill_between(span, span - floor, span + floor, color=FLOOR_COLOUR, label=f"+-{floor:g} {unit}")
            axis.plot(span, span, color="grey", lw=0.8)
            errors = np.abs(achieved[:, index] - commanded[:, index])
            colours = [PASS_COLOUR if e <= floor else FAIL_COLOUR for e in np.nan_to_num(errors, nan=np.inf)]
            axis.scatter(commanded[:, index], achieved[:, index], c=colours, s=18, zorder=3)
            axis.set_xlabel(f"commanded {name} ({unit})")
            axis.set_ylabel(f"achieved {name} ({unit})")
            axis.legend(fontsize=8, loc="upper left")
        axes[1].set_title("command grid: each point the mean over its robots after settling", fontsize=10)
        save(figure, "grid.png")

    push = report.details.get("push")
    if push and "curve" in push:
        speeds = [float(v) for v in push["curve"]]
        survival = [np.nan if v is None else v for v in push["curve"].values()]
        figure, axis = plt.subplots(figsize=(6, 3.5))
        axis.axhspan(FLOORS["push_survival"][0], 1.02, color=FLOOR_COLOUR)
        axis.plot(speeds, survival, marker="o")
        axis.set_ylim(-0.02, 1.02)
        axis.set_xlabel("push speed (m/s), random direction and gait phase")
        axis.set_ylabel("survival")
        axis.set_title(f"push curve, walking at {push['command'][0]:g} m/s", fontsize=10)
        save(figure, "push_curve.png")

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
                   help=f"the push push_survival scores, m/s added to the base (default {defaults.push_speed:g}); "
                        "the push curve adds 0.5 to 1.5")
    p.add_argument("--walk-speed", type=finite_speed, default=defaults.walk_speed,
                   help=f"push, coordination and standing trials: forward command in m/s (default "
                        f"{defaults.walk_speed:g})")
    p.add_argument("--grid-episodes", type=positive_int, default=None,
                   help="command grid: robots per point (default: a fifth of --episodes, at least 1)")
    p.add_argument("--grid-seconds", type=grid_seconds, default=defaults.grid_s,
                   help=f"command grid: how long each command is held (default {defaults.grid_s:g})")
    p.add_argument("--trials", nargs="+", choices=TRIALS, default=list(TRIALS), metavar="TRIAL",
                   help=f"the trials to run (default all: {' '.join(TRIALS)})")
    p.add_argument("--output", type=Path, metavar="DIR", help="where eval.json and the plots go")
    p.add_argument("--robot", type=Path, default=DEFAULT_ROBOT_DIR, help="robot description directory")
    return p


def main(argv: list[str] | None = None) -> int:
    p = parser()
    args = p.parse_args(argv)
    if (args.policy is None) == (args.run is None):
        p.error("give either POLICY (an .onnx file) or --run RUN_FOLDER")
    if args.policy is not None and (missing := missing_extra("train")):  # a run folder needs numpy only
        p.exit(2, f"hiwalk-eval: error: {missing}\n")
    try:
        if args.run is not None:
            read_run(args.run)  # every file whole and each cycle field as wide as meta.json says, first
            report = evaluate_run(args.run)
            output = args.output or args.run / "eval"
        else:
            cfg = EvalConfig(episodes=args.episodes, episode_s=args.seconds, seed=args.seed,
                             randomization=args.randomization, push_speed=args.push_speed,
                             walk_speed=args.walk_speed, grid_episodes=args.grid_episodes,
                             grid_s=args.grid_seconds, trials=tuple(t for t in TRIALS if t in args.trials))
            report = evaluate(args.policy, cfg, load_robot(args.robot))
            output = args.output or args.policy.with_name(f"{args.policy.stem}_eval")
    except USER_ERRORS as exc:
        p.exit(2, f"hiwalk-eval: error: {exc}\n")
    try:
        written = [write_report(report, output), *write_plots(report, output)]
    except OSError as exc:
        p.exit(2, f"hiwalk-eval: error: --output {output}: cannot write there ({exc.strerror or exc})\n")
    print("\n\n".join(text for text in (format_table(report), format_grid(report), format_push_curve(report))
                      if text))
    print("\n".join(str(path) for path in written))
    return 0


if __name__ == "__main__":
    sys.exit(main())
