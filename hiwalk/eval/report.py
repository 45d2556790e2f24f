"""What an evaluation's scores become, and the scores of a deploy run folder.

An EvalReport (hiwalk.eval.trials) -> a text table against the floors, the command grid and the push curve,
eval.json (written whole or not at all) and PNG plots. `evaluate_run` scores a deploy run folder
(`hiwalk-eval --run`) with the same metric functions as the simulated trials, where the robot's own
measurements allow: it needs numpy only, no torch or MuJoCo.
"""

from __future__ import annotations

import json
import logging
import math
import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hiwalk.deploy.telemetry import read_cycles, read_events, read_meta
from hiwalk.eval.errors import EvalError
from hiwalk.eval.metrics import (
    GAIT_METRICS,
    cycle_mean,
    gait_metrics,
    mean_tracking_error,
    steps_of,
    steps_since_change,
    tracking_mask,
)
from hiwalk.eval.settings import GAIT_SETTLE_S
from hiwalk.eval.trials import FLOORS, EvalReport, Traces
from hiwalk.plotting import pyplot
from hiwalk.train.config import GaitConfig

if TYPE_CHECKING:
    import matplotlib.pyplot as plt

log = logging.getLogger(__name__)
REPORT_FILE = "eval.json"
GAIT_CYCLES_SHOWN = 4
PASS_COLOUR, FAIL_COLOUR, FLOOR_COLOUR = "#4c9a4c", "#c84c4c", "#dcefdc"


# ----------------------------------------------------------------------------------------------------------
# scores -> a table, eval.json and plots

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
    """The push trial's survival at each push speed, one line."""
    push = report.details.get("push")
    if not push or "curve" not in push:
        return ""
    cells = "  ".join(f"{speed} m/s: {'n/a' if value is None or not np.isfinite(value) else f'{value:.0%}'}"
                      for speed, value in push["curve"].items())
    return f"push curve (survival, {push['robots_per_speed']} robots per speed, walking {push['command'][0]:g} m/s): " \
        + cells


def write_report(report: EvalReport, directory: Path) -> Path:
    """eval.json in `directory` (created), written atomically; returns its path."""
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
# a deploy run folder

def evaluate_run(folder: Path) -> EvalReport:
    """The gait metrics a deploy run allows: coordination, yaw tracking (IMU gyro), whether it fell.

    The robot measures neither its base velocity nor its foot contact, so there is no vx tracking and the
    symmetry index covers the hip swing only. Raises EvalError naming the folder.
    """
    folder = Path(folder)
    try:
        meta = read_meta(folder)
        cycles = read_cycles(folder)
        events = read_events(folder)
    except FileNotFoundError:
        raise EvalError(f"{folder}: not a deploy run folder (no meta.json; expected runs/deploy/<time>)") from None
    except (ValueError, OSError) as exc:
        raise EvalError(f"{folder}: unreadable run folder ({exc})") from None
    if not cycles:
        raise EvalError(f"{folder}: the run recorded no cycles (it ended before the loop started)")
    try:
        joints, states = meta["joint_names"], meta["states"]
        policy = meta["policy_metadata"]
        dt, cycle_time = 1.0 / policy["policy_rate_hz"], policy["cycle_time"]
        walking = cycles["state"] == states.index("walk")
        gait = policy.get("gait")
        if gait is None:  # a hiwalk-policy/2 record: the joints the training defaults swing
            defaults = GaitConfig()
            gait = {"arms": defaults.arms, "left_leg": defaults.left_leg, "right_leg": defaults.right_leg}
            log.warning(f"{folder}: the run's policy record ({policy.get('format')}) carries no gait joints: "
                        f"the gait is scored on the training defaults' joints")
        shoulder = cycles["position"][:, [joints.index(j) for j in gait["arms"]]].astype(float)
        hip = cycles["position"][:, [joints.index(gait["left_leg"][0]),
                                     joints.index(gait["right_leg"][0])]].astype(float)
        command = cycles["command"].astype(float)
        gyro_z = cycles["imu_gyro"][:, 2].astype(float)
        time = cycles["time"].astype(float)
    except (AttributeError, KeyError, TypeError, ValueError, ZeroDivisionError) as exc:
        raise EvalError(f"{folder}: not a deploy run this version can read (missing or bad {exc})") from None

    trips = [e for e in events if e.get("kind") == "trip"]
    fell = any(e.get("cause") == "tilt" for e in trips)
    # NaN commands outside WALK make each entry into walking a command change: settling restarts there
    track = tracking_mask(walking[:, None], command[:, None], dt)[:, 0]
    yaw = mean_tracking_error(cycle_mean(gyro_z[:, None], steps_of(cycle_time, dt))[:, 0], command[:, 2], dt, track)
    walked_for = steps_since_change(walking[:, None, None])[:, 0]
    moving = walking & (np.abs(np.nan_to_num(command)).max(1) > 0) & (walked_for >= steps_of(GAIT_SETTLE_S, dt))
    if moving.sum() >= steps_of(cycle_time, dt):
        gait_values = gait_metrics(shoulder[moving], hip[moving], None)
    else:
        gait_values = dict.fromkeys((*GAIT_METRICS, "hip_swing_symmetry_index"), math.nan)
    metrics = {"fall_rate": float(fell), "yaw_rate_tracking_error": yaw, **gait_values}
    traces = Traces(gait_cycle_s=cycle_time, gait_time=time[moving], shoulder_pitch=shoulder[moving],
                    hip_pitch=hip[moving], tracking_time=time,
                    tracking={"yaw rate (rad/s), IMU": (np.where(walking, gyro_z, np.nan), command[:, 2])})
    details = {"robot": meta.get("robot"), "policy": meta.get("policy"), "exit": meta.get("exit"),
               "message": meta.get("message"), "walking_s": float(walking.sum() * dt),
               "gait_samples_s": float(moving.sum() * dt),
               "trips": [{"t": e.get("t"), "cause": e.get("cause"), "detail": e.get("detail")} for e in trips]}
    return EvalReport(str(folder), metrics, details, None, traces)
