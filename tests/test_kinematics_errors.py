"""Each kind of bad kinematics.yaml fails with one clear line naming the file, the link and the field."""

from __future__ import annotations

import re
import shutil
from collections.abc import Callable
from pathlib import Path

import pytest
import yaml

from hiwalk.description import main as generate_main
from hiwalk.description import read_kinematics
from hiwalk.robot import DEFAULT_ROBOT_DIR, RobotConfigError, read_robot


def _broken_copy(tmp_path: Path, edit: Callable[[list[dict]], None]) -> Path:
    directory = tmp_path / "hi"
    shutil.copytree(DEFAULT_ROBOT_DIR, directory)
    data = yaml.safe_load((directory / "kinematics.yaml").read_text())
    edit(data["links"])
    (directory / "kinematics.yaml").write_text(yaml.safe_dump(data, sort_keys=False))
    return directory


CASES = {
    "no mass": (lambda links: links[0]["inertial"].pop("mass"), r"links\[0\] \(pelvis\)\.inertial\.mass: missing"),
    "a negative mass": (lambda links: links[1]["inertial"].update(mass=-1.0),
                        r"links\[1\] \(l_hip_pitch_link\)\.inertial\.mass: expected greater than 0, got -1\.0"),
    "an inertia of five values": (lambda links: links[1]["inertial"]["inertia"].pop(),
                                  r"links\[1\] \(l_hip_pitch_link\)\.inertial\.inertia: expected at least 6 items"),
    "a box of no size": (lambda links: links[0]["collision"][0].update(size=[0.09, 0.0, 0.09]),
                         r"links\[0\] \(pelvis\)\.collision\[0\]\.size\[1\]: expected greater than 0"),
    "an unknown collision group": (
        lambda links: links[0]["collision"][0].update(group="hand"),
        r"links\[0\] \(pelvis\)\.collision\[0\]\.group: expected 'foot' or 'body', got 'hand'"),
    "an unknown field": (lambda links: links[2].update(visual=[]),
                         r"links\[2\] \(l_hip_roll_link\)\.visual: unknown field"),
    "a parent further down the tree": (lambda links: links[1].update(parent="l_hip_roll_link"),
                                       r"links\[1\] \(l_hip_pitch_link\)\.parent: expected an earlier link"),
    "a second root": (lambda links: links[1].pop("parent"),
                      r"links\[1\] \(l_hip_pitch_link\)\.parent: expected an earlier link \(only the root, the "
                      r"first, has none\), got None"),
    "a link on no joint": (lambda links: links[3].pop("joint"),
                           r"links\[3\] \(l_hip_yaw_link\)\.joint: expected a joint on every link but the root"),
    "a link name given twice": (lambda links: links[2].update(name="l_hip_pitch_link"),
                                r"links\[2\] \(l_hip_pitch_link\)\.name: duplicate link name"),
    "a site off the link": (lambda links: links[6]["sites"].update(l_foot_site=[0, 0]),
                            r"links\[6\] \(l_foot_link\)\.sites\.l_foot_site: expected at least 3 items"),
    "joints out of robot.yaml's order": (lambda links: links[1].update(joint="l_hip_roll") or links[2].update(
        joint="l_hip_pitch"), r"the joints of the tree, in order, are \['l_hip_roll', 'l_hip_pitch'"),
}


@pytest.mark.parametrize("case", CASES)
def test_bad_kinematics_fail_with_one_clear_line(tmp_path, case):
    edit, expected = CASES[case]
    directory = _broken_copy(tmp_path, edit)
    with pytest.raises(RobotConfigError, match=expected) as caught:
        read_kinematics(read_robot(directory))
    assert str(caught.value).startswith(f"{directory / 'kinematics.yaml'}: ") and "\n" not in str(caught.value)


def test_a_key_given_twice_is_refused_with_its_line(tmp_path):
    directory = tmp_path / "hi"
    shutil.copytree(DEFAULT_ROBOT_DIR, directory)
    path = directory / "kinematics.yaml"
    path.write_text(path.read_text().replace("mass: 1.5958,", "mass: 1.5958, mass: 15.958,", 1))
    with pytest.raises(RobotConfigError, match=re.escape(f"{path}: line 12: not valid YAML (key 'mass' given twice")):
        read_kinematics(read_robot(directory))


def test_the_generator_reports_a_bad_file_in_one_line_and_writes_nothing(tmp_path, capsys):
    directory = _broken_copy(tmp_path, lambda links: links[1]["inertial"].update(mass="heavy"))
    before = (directory / "hi.xml").read_bytes()
    assert generate_main([str(directory)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "inertial.mass: expected a valid number, got 'heavy'" in err
    assert (directory / "hi.xml").read_bytes() == before
