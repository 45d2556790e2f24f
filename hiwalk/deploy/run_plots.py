"""The PNG plots of a deploy run folder (hiwalk-plot's drawing: the files its docstring lists), from the run's
records read back checked."""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from hiwalk.deploy.telemetry import CYCLES_DIR, META_FILE, RunFolderError, read_run, run_notes
from hiwalk.observation import quat_to_rpy
from hiwalk.plotting import pyplot

if TYPE_CHECKING:
    import matplotlib.pyplot as plt

log = logging.getLogger("hiwalk.deploy.plot")
STATE_COLOURS = {"passive": "#dddddd", "ramp": "#fde2b3", "stand": "#cfe8cf", "walk": "#cfe0f5",
                 "damp": "#f5c6c6"}
ARM_LEG_PAIRS = (("l_shoulder_pitch", "r_hip_pitch"), ("r_shoulder_pitch", "l_hip_pitch"))


class PlotError(ValueError):
    """A folder that is not a deploy run; the message names it."""


def _shade_states(axis: plt.Axes, time: np.ndarray, states: np.ndarray, names: list[str]) -> None:
    edges = np.flatnonzero(np.diff(states)) + 1
    starts = np.concatenate([[0], edges])
    ends = np.concatenate([edges, [len(states)]])
    for start, end in zip(starts, ends, strict=True):
        colour = STATE_COLOURS.get(names[states[start]])
        if colour is not None:
            axis.axvspan(time[start], time[min(end, len(time) - 1)], color=colour, alpha=0.6, lw=0)


def _joint_grid(count: int) -> tuple[plt.Figure, np.ndarray]:
    plt = pyplot()
    columns = 4
    rows = -(-count // columns)
    figure, axes = plt.subplots(rows, columns, figsize=(4 * columns, 2.4 * rows), sharex=True, squeeze=False)
    for axis in axes.flat[count:]:
        axis.set_visible(False)
    return figure, axes.flat


PLOTTED = ("time", "state", "tilt", "imu_quaternion", "position", "target", "torque", "torque_estimate")


def _check_plotted(folder: Path, meta: dict[str, Any], cycles: dict[str, np.ndarray]) -> None:
    """What the plots read beyond what read_run checks: the fields themselves, the tilt threshold, a walk state."""
    missing = [name for name in PLOTTED if name not in cycles]
    if missing:
        raise PlotError(f"{folder / CYCLES_DIR}: field {missing[0]}: missing")
    if "walk" not in meta["states"]:
        raise PlotError(f"{folder / META_FILE}: states: expected 'walk' among {meta['states']}")
    safety = meta.get("safety")
    tilt = safety.get("max_tilt_rad") if isinstance(safety, dict) else None
    if isinstance(tilt, bool) or not isinstance(tilt, (int, float)) or not math.isfinite(tilt):
        raise PlotError(f"{folder / META_FILE}: safety.max_tilt_rad: expected a finite number, got {tilt!r}")


def plot_run(folder: str | Path) -> list[Path]:
    """Write every plot of the run; returns the PNG paths."""
    folder = Path(folder)
    if not (folder / META_FILE).is_file():
        raise PlotError(f"{folder}: not a deploy run folder (no {META_FILE})")
    try:
        meta, cycles, events = read_run(folder)
    except RunFolderError as exc:
        raise PlotError(str(exc)) from None
    if not cycles:
        raise PlotError(f"{folder}: the run recorded no cycles (it ended before the loop started)")
    _check_plotted(folder, meta, cycles)
    for note in run_notes(meta, cycles):  # before any figure: what the plots cannot show
        log.warning(f"hiwalk-plot: {folder}: {note}")
    out = folder / "plots"
    out.mkdir(exist_ok=True)
    time, states, names = cycles["time"], cycles["state"], meta["states"]
    joints = meta["joint_names"]
    policy = [joints.index(name) for name in meta["policy_joint_names"]]
    written = []
    plt = pyplot()

    def save(figure: plt.Figure, name: str) -> None:
        figure.tight_layout()
        path = out / name
        figure.savefig(path, dpi=90)
        plt.close(figure)
        written.append(path)

    def joint_figure(lines: tuple[tuple[str, str, float], ...], title: str, name: str) -> None:
        """One panel per policy joint, a line per (cycle field, label, width)."""
        figure, axes = _joint_grid(len(policy))
        for axis, i in zip(axes, policy, strict=False):
            _shade_states(axis, time, states, names)
            for field, label, width in lines:
                axis.plot(time, cycles[field][:, i], label=label, lw=width)
            axis.set_title(joints[i], fontsize=9)
        axes[0].legend(fontsize=7)
        figure.suptitle(f"{folder.name}: {title}")
        save(figure, name)

    joint_figure((("target", "target", 1.0), ("position", "measured", 1.0)),
                 "joint targets vs positions (rad)", "joints.png")
    joint_figure((("torque", "measured", 1.0), ("torque_estimate", "safety estimate", 0.8)),
                 "joint torques (Nm)", "torques.png")

    rpy = quat_to_rpy(np, cycles["imu_quaternion"].astype(float))
    figure, (top, bottom) = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    for axis in (top, bottom):
        _shade_states(axis, time, states, names)
    for k, label in enumerate(("roll", "pitch", "yaw")):
        top.plot(time, rpy[:, k], label=label, lw=1.0)
    top.set_ylabel("IMU orientation (rad)")
    top.legend(fontsize=8)
    bottom.plot(time, cycles["tilt"], lw=1.0, label="base tilt")
    bottom.axhline(meta["safety"]["max_tilt_rad"], color="r", ls="--", lw=0.8, label="trip threshold")
    bottom.set_ylabel("tilt (rad)")
    bottom.set_xlabel("time (s)")
    bottom.legend(fontsize=8)
    save(figure, "orientation.png")

    walking = states == names.index("walk")
    figure, axes_pair = plt.subplots(1, 2, figsize=(10, 4.5))
    for axis, (arm, leg) in zip(axes_pair, ARM_LEG_PAIRS, strict=True):
        if arm in joints and leg in joints:
            a, b = joints.index(arm), joints.index(leg)
            axis.plot(cycles["position"][walking, b], cycles["position"][walking, a], lw=0.8)
        axis.set_xlabel(f"{leg} (rad)")
        axis.set_ylabel(f"{arm} (rad)")
        axis.set_title(f"{arm} vs {leg}" + ("" if walking.any() else " (no walking)"), fontsize=9)
    figure.suptitle(f"{folder.name}: arm-leg phase while walking")
    save(figure, "arm_leg_phase.png")

    figure, axis = plt.subplots(figsize=(10, 4))
    # "request" came with the two-transaction cycle: a run folder from before it has none.
    for name in (n for n in ("work", "request", "send", "receive", "lateness") if n in cycles):
        axis.plot(time, cycles[name] * 1e3, lw=0.8, label=name)
    for event in events:
        if event["kind"] == "trip":
            axis.axvline(event["t"], color="r", lw=0.8)
    axis.set_ylabel("ms")
    axis.set_xlabel("time (s)")
    axis.legend(fontsize=8)
    axis.set_title(f"{folder.name}: loop timing (red: safety trips)")
    save(figure, "timing.png")
    return written
