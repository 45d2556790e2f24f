"""Which model files hiwalk-deploy checks against robot.yaml: hi.urdf always (the safety layer runs it), hi.xml
with --mock only (MuJoCo runs it there, and only there)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from hiwalk.deploy.session import Session, SessionError, SessionOptions
from hiwalk.robot import DEFAULT_ROBOT_DIR

LOWER_LIMIT = {"hi.xml": ('range="-1.6 ', 'range="-1.5 '), "hi.urdf": ('lower="-1.6"', 'lower="-1.5"')}


def doctored(tmp_path: Path, model_file: str) -> Path:
    """A copy of the shipped description whose `model_file` gives l_hip_pitch another lower limit."""
    directory = tmp_path / "hi"
    shutil.copytree(DEFAULT_ROBOT_DIR, directory)
    path = directory / model_file
    before, joint = path.read_text().split('name="l_hip_pitch"', 1)
    old, new = LOWER_LIMIT[model_file]
    assert old in joint, f"{model_file}: l_hip_pitch's lower limit is no longer -1.6; update this test"
    path.write_text(before + 'name="l_hip_pitch"' + joint.replace(old, new, 1))
    return directory


@pytest.mark.parametrize("mock", [False, True])
def test_a_urdf_that_disagrees_with_robot_yaml_is_refused(tmp_path, mock):
    with pytest.raises(SessionError, match=r"hi\.urdf: joint l_hip_pitch: position_limits") as refusal:
        Session(SessionOptions(robot=doctored(tmp_path, "hi.urdf"), mock=mock))
    assert refusal.value.code == "refused"


def test_the_mujoco_model_is_checked_where_mujoco_runs_it(tmp_path):
    robot = doctored(tmp_path, "hi.xml")
    assert Session(SessionOptions(robot=robot)).robot.directory == robot  # the robot never loads hi.xml
    with pytest.raises(SessionError, match=r"hi\.xml: joint l_hip_pitch: position_limits") as refusal:
        Session(SessionOptions(robot=robot, mock=True))
    assert refusal.value.code == "refused"
