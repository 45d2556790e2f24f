"""A standing check of the model: hold the default pose under the actuators' PD for a while and report drift.

    python -m hiwalk.standing --seconds 10

It proves the description is physically sane (masses, gains, contacts, solver) before anything learns on it.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass

import mujoco
import numpy as np

from hiwalk.robot import DEFAULT_ROBOT_DIR, Robot, RobotConfigError, load_robot


@dataclass(frozen=True)
class StandReport:
    seconds: float
    base_height_start: float
    base_height_end: float
    max_tilt_rad: float
    min_limit_margin_rad: float
    solver_warnings: dict[str, int]

    @property
    def height_drift(self) -> float:
        return self.base_height_end - self.base_height_start


def stand(robot: Robot, seconds: float = 10.0, settle_seconds: float = 0.1) -> StandReport:
    """Simulate the robot from its `default` keyframe with PD targets at the default pose."""
    model = mujoco.MjModel.from_xml_path(str(robot.mjcf_path))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("default").id)
    lower, upper = model.jnt_range[1:].T
    settle_steps = round(settle_seconds / model.opt.timestep)
    start_height = float("nan")
    max_tilt, min_margin = 0.0, np.inf
    for step in range(round(seconds / model.opt.timestep)):
        mujoco.mj_step(model, data)
        if step == settle_steps:
            start_height = float(data.qpos[2])
        joints = data.qpos[7:]
        min_margin = min(min_margin, float(np.min(np.minimum(joints - lower, upper - joints))))
        up = data.xmat[model.body(robot.links.base).id].reshape(3, 3)[2, 2]
        max_tilt = max(max_tilt, float(np.arccos(np.clip(up, -1.0, 1.0))))
    warnings = {mujoco.mjtWarning(i).name: int(w.number) for i, w in enumerate(data.warning) if w.number}
    return StandReport(seconds, start_height, float(data.qpos[2]), max_tilt, min_margin, warnings)


def main(argv: list[str] | None = None) -> int:
    """python -m hiwalk.standing: hold the default pose under PD and say whether the robot stands."""
    parser = argparse.ArgumentParser(description="Check that the robot stands under PD at its default pose.")
    parser.add_argument("--robot", default=str(DEFAULT_ROBOT_DIR), help="robot description directory")
    parser.add_argument("--seconds", type=float, default=10.0)
    args = parser.parse_args(argv)
    try:
        robot = load_robot(args.robot)
    except RobotConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    report = stand(robot, args.seconds)
    ok = abs(report.height_drift) < 0.02 and report.min_limit_margin_rad > 0 and not report.solver_warnings
    print(
        f"{robot.name}: stood {report.seconds:.1f} s: base height {report.base_height_start:.4f} -> "
        f"{report.base_height_end:.4f} m (drift {report.height_drift * 100:+.2f} cm), max tilt "
        f"{np.degrees(report.max_tilt_rad):.2f} deg, "
        f"closest joint limit {report.min_limit_margin_rad:.3f} rad, "
        f"solver warnings {report.solver_warnings or 'none'}: {'OK' if ok else 'FAILED'}"
    )
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
