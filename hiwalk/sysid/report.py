"""What hiwalk-sysid writes: identified.yaml (an actuator file: hiwalk-mock --actuators and hiwalk-train
--identified read it) and report.png (logged against simulated joint positions, before and after)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import yaml

from hiwalk.robot import Robot
from hiwalk.sysid.identify import Fit
from hiwalk.sysid.parameters import FIT_TERMS

IDENTIFIED_FILE = "identified.yaml"
REPORT_FILE = "report.png"


def identified_record(fit: Fit, robot: Robot, runs: list[str], physics_dt: float) -> dict[str, Any]:
    """identified.yaml's content: the values as actuator-file terms, and how they were found."""
    def as_file_terms(per_model: dict[str, dict[str, float]]) -> dict[str, dict[str, float]]:
        return {model: {file_term: round(float(v[term.name]), 7) for term in FIT_TERMS if term.name in v
                        for file_term in term.file_terms} for model, v in per_model.items()}

    return {
        "motors": as_file_terms(fit.values),
        "identification": {
            "robot": robot.name, "description_hash": robot.description_hash, "runs": runs,
            "physics_dt": physics_dt,
            "intervals_95": as_file_terms(fit.intervals),  # the fitted terms' half-widths
            "robot_yaml": as_file_terms(fit.nominal),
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


def write_report(path: Path, fit: Fit, robot: Robot, window_s: float = 4.0) -> None:
    """Per motor model its most moved joint over `window_s` of the first run, then every joint's RMS error."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    trace = fit.traces[0]
    groups: dict[str, list[int]] = {}
    for i, joint in enumerate(robot.joints):
        groups.setdefault(joint.motor.model.name, []).append(i)
    figure, axes = plt.subplots(len(groups) + 1, 1, figsize=(11, 3 * (len(groups) + 1)))
    times = trace["times"] - trace["times"][0]
    middle = times[-1] / 2
    shown = (times >= middle) & (times <= middle + window_s)
    for axis, (model, joints) in zip(axes, sorted(groups.items()), strict=False):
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
    figure.tight_layout()
    figure.savefig(path, dpi=80)
    plt.close(figure)
