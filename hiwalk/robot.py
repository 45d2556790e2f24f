"""The robot description as every part loads it: robot.yaml read and validated (robot_file.py), then both model
files cross-checked against it (model_check.py). The description's names are re-exported from robot_file."""

from __future__ import annotations

from pathlib import Path

from hiwalk.model_check import check_models
from hiwalk.robot_file import (
    COMMAND_AXES,
    DEFAULT_ROBOT_DIR,
    Joint,
    Motor,
    MotorSpec,
    Robot,
    RobotConfigError,
    StanceBalance,
    read_robot,
)

__all__ = [
    "COMMAND_AXES", "DEFAULT_ROBOT_DIR", "Joint", "Motor", "MotorSpec", "Robot", "RobotConfigError",
    "StanceBalance", "load_robot", "read_robot",
]


def load_robot(directory: str | Path = DEFAULT_ROBOT_DIR) -> Robot:
    """`<directory>/robot.yaml` read and validated, and hi.xml and hi.urdf cross-checked against it."""
    robot = read_robot(directory)
    check_models(robot)
    return robot
