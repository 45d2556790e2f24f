"""What hiwalk-sysid writes: identified.yaml (an actuator file: hiwalk-mock --actuators and hiwalk-train
--identified read it) and report.png (a hung fit: logged against simulated joint positions, before and after; a
walking fit: the rigid body's torque against the identified motors', and every joint's imbalance)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import yaml

from hiwalk.robot import Robot
from hiwalk.sysid.identify import Fit
from hiwalk.sysid.parameters import FIT_TERMS
from hiwalk.sysid.walking_fit import WalkingFit

IDENTIFIED_FILE = "identified.yaml"
REPORT_FILE = "report.png"


def _as_file_terms(per_model: dict[str, dict[str, float]]) -> dict[str, dict[str, float]]:
    return {model: {file_term: round(float(v[term.name]), 7) for term in FIT_TERMS if term.name in v
                    for file_term in term.file_terms} for model, v in per_model.items()}


def _overall(per_joint: np.ndarray) -> float:
    return round(float(np.sqrt(np.nanmean(per_joint**2))), 7)


def walking_record(fit: WalkingFit, robot: Robot, runs: list[str], physics_dt: float) -> dict[str, Any]:
    """identified.yaml's content for a walking fit: as identified_record's, the error being the cycles' mean
    torque imbalance (N m) over the free cycles instead of a simulated position error."""
    return {
        "motors": _as_file_terms(fit.values),
        "identification": {
            "robot": robot.name, "description_hash": robot.description_hash, "runs": runs, "kind": "walking",
            "physics_dt": physics_dt,
            "intervals_95": _as_file_terms(fit.intervals),
            "robot_yaml": _as_file_terms(fit.nominal),
            "torque_rms_nm": {"before": _overall(fit.torque_rms_before), "after": _overall(fit.torque_rms_after)},
            "free_cycles": fit.cycles,  # per motor model: the (cycle, joint) pairs the fit used
            "iterations": fit.iterations, "seconds": round(fit.seconds, 1), "cpu_seconds": round(fit.cpu_seconds, 1),
            "delay_meaning": "from a logged cycle to its target acting, as the log sees it (the loop's latency)",
        },
    }


def identified_record(fit: Fit, robot: Robot, runs: list[str], physics_dt: float) -> dict[str, Any]:
    """identified.yaml's content: the values as actuator-file terms, and how they were found."""
    return {
        "motors": _as_file_terms(fit.values),
        "identification": {
            "robot": robot.name, "description_hash": robot.description_hash, "runs": runs,
            "physics_dt": physics_dt,
            "intervals_95": _as_file_terms(fit.intervals),  # the fitted terms' half-widths
            "robot_yaml": _as_file_terms(fit.nominal),
            "position_rms_rad": {"before": round(float(np.sqrt(np.mean(fit.position_rms_before**2))), 7),
                                 "after": round(float(np.sqrt(np.mean(fit.position_rms_after**2))), 7)},
            "iterations": fit.iterations, "seconds": round(fit.seconds, 1),
            "cpu_seconds": round(fit.cpu_seconds, 1),
            "delay_meaning": "from a logged cycle to its target acting, as the log sees it (the loop's latency)",
        },
    }


def write_identified(path: Path, record: dict[str, Any]) -> None:
    """The record as YAML, under a comment that says what it is."""
    header = ("# hiwalk-sysid: the motors identified from the runs below (docs/sysid.md); an actuator file for\n"
              "# hiwalk-mock --actuators and hiwalk-train --identified\n")
    path.write_text(header + yaml.safe_dump(record, sort_keys=False))


def _figure(trace: dict[str, np.ndarray], robot: Robot, window_s: float) -> tuple[Any, Any, list, np.ndarray, Any]:
    """A figure with a row per motor model (the models and their joints, sorted) and one for every joint; the
    times of the trace from its start, and the `window_s` from its middle that the rows show."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups: dict[str, list[int]] = {}
    for i, joint in enumerate(robot.joints):
        groups.setdefault(joint.motor.model.name, []).append(i)
    figure, axes = plt.subplots(len(groups) + 1, 1, figsize=(11, 3 * (len(groups) + 1)))
    times = trace["times"] - trace["times"][0]
    middle = times[-1] / 2
    shown = (times >= middle) & (times <= middle + window_s)
    return figure, axes, sorted(groups.items()), times, shown


def _save(figure: Any, path: Path) -> None:
    import matplotlib.pyplot as plt

    figure.tight_layout()
    figure.savefig(path, dpi=80)
    plt.close(figure)


def write_report(path: Path, fit: Fit, robot: Robot, window_s: float = 4.0) -> None:
    """Per motor model its most moved joint over `window_s` of the first run, then every joint's RMS error."""
    trace = fit.traces[0]
    figure, axes, groups, times, shown = _figure(trace, robot, window_s)
    for axis, (model, joints) in zip(axes, groups, strict=False):
        j = max(joints, key=lambda i: np.ptp(trace["measured"][:, i]))
        for key, style in (("measured", "k-"), ("before", "r--"), ("after", "b:")):
            axis.plot(times[shown], trace[key][shown, j], style, label=f"{key}")
        axis.set_title(f"{robot.joint_names[j]} ({model}): logged and simulated position")
        axis.set_ylabel("rad")
        axis.legend(loc="upper right")
    axis = axes[-1]
    x = np.arange(len(robot.joints))
    axis.bar(x - 0.2, fit.position_rms_before * 1e3, 0.4, color="r", label="before (robot.yaml)")
    axis.bar(x + 0.2, fit.position_rms_after * 1e3, 0.4, color="b", label="after (identified)")
    axis.set_xticks(x, robot.joint_names, rotation=70, fontsize=7)
    axis.set_ylabel("position RMS error (mrad)")
    axis.set_yscale("log")
    axis.legend()
    _save(figure, path)


def write_walking_report(path: Path, fit: WalkingFit, robot: Robot, window_s: float = 4.0) -> None:
    """Per motor model its most often free joint over `window_s` of the first run (the rigid body's mean torque
    over each free cycle against the identified motors'), then every joint's imbalance before and after."""
    trace = fit.traces[0]
    figure, axes, groups, times, shown = _figure(trace, robot, window_s)
    for axis, (model, joints) in zip(axes, groups, strict=False):
        j = max(joints, key=lambda i: trace["free"][:, i].sum())
        free = shown & trace["free"][:, j]
        axis.plot(times[free], trace["measured"][free, j], "k.", label="rigid body (inverse dynamics)")
        axis.plot(times[free], trace["after"][free, j], "b+", label="motor, identified")
        axis.set_title(f"{robot.joint_names[j]} ({model}): mean torque over each contact-free cycle")
        axis.set_ylabel("N m")
        axis.legend(loc="upper right")
    axis = axes[-1]
    x = np.arange(len(robot.joints))
    axis.bar(x - 0.2, fit.torque_rms_before, 0.4, color="r", label="before (robot.yaml)")
    axis.bar(x + 0.2, fit.torque_rms_after, 0.4, color="b", label="after (identified)")
    axis.set_xticks(x, robot.joint_names, rotation=70, fontsize=7)
    axis.set_ylabel("torque imbalance RMS (N m)")
    axis.set_yscale("log")
    axis.legend()
    _save(figure, path)
