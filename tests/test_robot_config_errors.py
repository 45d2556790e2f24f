"""Each kind of bad robot.yaml fails with one clear line naming the file and the field."""

from __future__ import annotations

import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
import yaml

from hiwalk.robot import DEFAULT_ROBOT_DIR, RobotConfigError, load_robot


def _broken_copy(tmp_path: Path, edit: Callable[[dict], None]) -> Path:
    directory = tmp_path / "hi"
    shutil.copytree(DEFAULT_ROBOT_DIR, directory)
    data = yaml.safe_load((directory / "robot.yaml").read_text())
    edit(data)
    (directory / "robot.yaml").write_text(yaml.safe_dump(data, sort_keys=False))
    return directory


def _joint(data: dict, name: str) -> dict:
    return next(j for j in data["joints"] if j["name"] == name)


CASES = {
    "missing field": (
        lambda d: _joint(d, "l_knee").pop("kp"),
        r"joints\[3\] \(l_knee\)\.kp: missing required field",
    ),
    "unknown field": (
        lambda d: _joint(d, "l_knee").update(stifness=3.0),
        r"joints\[3\] \(l_knee\)\.stifness: unknown field",
    ),
    "unknown joint": (
        lambda d: d["parallel_ankles"][0].update(pitch="l_ankle_pitchh"),
        r"parallel_ankles\[0\]\.pitch: unknown joint 'l_ankle_pitchh'",
    ),
    "duplicate CAN id": (
        lambda d: _joint(d, "l_knee")["motor"].update(id=2),
        r"joints\[3\] \(l_knee\)\.motor\.id: CAN id 2 on can0 is already used by l_hip_roll",
    ),
    "limit lower > upper": (
        lambda d: _joint(d, "l_hip_yaw").update(position_limits=[1.0, -1.0]),
        r"joints\[2\] \(l_hip_yaw\)\.position_limits: lower limit 1.0 > upper limit -1.0",
    ),
    "joint missing from a model file": (
        lambda d: _joint(d, "r_wrist_yaw").update(name="r_wrist_roll"),
        r"hi\.xml: joint r_wrist_roll of robot.yaml is missing from the model",
    ),
    "wrong type": (
        lambda d: d["control"].update(policy_rate_hz="fast"),
        r"control\.policy_rate_hz: expected a valid number, got 'fast'",
    ),
    "unknown motor model": (
        lambda d: _joint(d, "l_knee")["motor"].update(model="9999"),
        r"motor\.model: unknown motor model '9999'",
    ),
    "unknown firmware (the removed hybrid table)": (
        lambda d: d["can"].update(firmware="hightorque-new-protocol"),
        r"can\.firmware: expected 'hightorque-v0\.3\.3', got 'hightorque-new-protocol'",
    ),
    "an FD firmware on classic CAN": (
        lambda d: d["can"].update(fd=False),
        r"can\.fd: firmware hightorque-v0\.3\.3 speaks CAN-FD only .*expected true",
    ),
    "a command timeout that switches the stale-motor rule off": (
        lambda d: d["can"].update(command_timeout_ms=30000),
        r"can\.command_timeout_ms: expected less than or equal to 200, got 30000",
    ),
    "a command timeout just over the safe range": (
        lambda d: d["can"].update(command_timeout_ms=201),
        r"can\.command_timeout_ms: expected less than or equal to 200, got 201",
    ),
    "a command timeout under two of the loop's frames": (
        lambda d: d["can"].update(command_timeout_ms=19),
        r"can\.command_timeout_ms: expected greater than or equal to 20, got 19",
    ),
    "a balance gain over its range": (
        lambda d: d["stance_balance"].update(k_angle=5.0),
        r"stance_balance\.k_angle: expected less than or equal to 2, got 5\.0",
    ),
    "no stiffness": (
        lambda d: _joint(d, "l_knee").update(kp=0.0),
        r"joints\[3\] \(l_knee\)\.kp: expected greater than 0, got 0.0",
    ),
    "no damping": (
        lambda d: _joint(d, "l_knee").update(kd=0.0),
        r"joints\[3\] \(l_knee\)\.kd: expected greater than 0, got 0.0",
    ),
    "a limit range that is empty": (
        lambda d: _joint(d, "l_hip_yaw").update(position_limits=[0.5, 0.5], default_position=0.5),
        r"joints\[2\] \(l_hip_yaw\)\.position_limits: an empty range",
    ),
    "a rate no bus carries": (
        lambda d: d["control"].update(policy_rate_hz=2000, physics_timestep=0.0005),
        r"control\.policy_rate_hz: expected less than or equal to 1000, got 2000",
    ),
    "a joint in two ankles": (
        lambda d: d["parallel_ankles"][1].update(pitch="l_ankle_pitch"),
        r"parallel_ankles\[1\]\.pitch: joint 'l_ankle_pitch' is already in a parallel ankle",
    ),
    "rest pose outside the limits": (
        lambda d: d["rest_pose"].update(l_knee=2.5),
        r"rest_pose\.l_knee: 2.5 is outside l_knee's position_limits \[0.0, 2.23\]",
    ),
    "a policy joint without its index": (
        lambda d: _joint(d, "l_knee").pop("policy_index"),
        r"joints\[3\] \(l_knee\)\.policy_index: missing required field",
    ),
    "a held joint with an index": (
        lambda d: _joint(d, "waist_yaw").update(policy_index=14),
        r"joints\[12\] \(waist_yaw\)\.policy_index: a held joint has no policy_index",
    ),
    "ports that are not a list": (
        lambda d: d["can"].update(ports="can0"),
        r"can\.ports: expected a list, got 'can0'",
    ),
    "motor models that are not a mapping": (
        lambda d: d.update(motor_models=["5047_36"]),
        r"motor_models: expected a mapping, got \['5047_36'\]",
    ),
    "a motor direction of 2": (
        lambda d: _joint(d, "l_knee")["motor"].update(direction=2),
        r"joints\[3\] \(l_knee\)\.motor\.direction: expected 1 or -1, got 2",
    ),
    "rest pose of no joint": (
        lambda d: d["rest_pose"].update(l_kne=1.0),
        r"rest_pose\.l_kne: unknown joint",
    ),
    "an ankle balance gain that would oscillate": (
        lambda d: d["stance_balance"].update(k_rate=0.5),
        r"stance_balance\.k_rate: expected less than or equal to 0\.2, got 0\.5",
    ),
    "an ankle balance without its limit": (
        lambda d: d["stance_balance"].pop("max_offset_rad"),
        r"stance_balance\.max_offset_rad: missing required field",
    ),
    "an ankle balance on a robot without ankles": (
        lambda d: d.update(parallel_ankles=[]),
        r"stance_balance: the balance moves the ankles: expected parallel_ankles to name them",
    ),
}


def test_a_key_given_twice_is_refused_with_its_line(tmp_path):
    directory = tmp_path / "hi"
    shutil.copytree(DEFAULT_ROBOT_DIR, directory)
    text = (directory / "robot.yaml").read_text()
    (directory / "robot.yaml").write_text(text.replace("kp: 60.0, kd: 1.5,", "kp: 60.0, kd: 1.5, kp: 600.0,", 1))
    with pytest.raises(RobotConfigError, match=r"robot\.yaml: line \d+: not valid YAML \(key 'kp' given twice"):
        load_robot(directory)


@pytest.mark.parametrize("case", CASES)
def test_bad_yaml_fails_with_one_clear_line(tmp_path, case):
    edit, expected = CASES[case]
    directory = _broken_copy(tmp_path, edit)
    with pytest.raises(RobotConfigError, match=expected) as info:
        load_robot(directory)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(str(directory / "robot.yaml")) or "hi.xml" in message


def test_limits_in_yaml_that_disagree_with_the_model_are_caught(tmp_path):
    directory = _broken_copy(tmp_path, lambda d: _joint(d, "l_knee").update(position_limits=[0.0, 2.0]))
    with pytest.raises(
        RobotConfigError, match=r"joint l_knee: position_limits is \[0.0, 2.23\] in the model"
    ):
        load_robot(directory)


def test_the_cli_reports_a_bad_file_in_one_line(tmp_path):
    directory = _broken_copy(tmp_path, lambda d: d.pop("can"))
    result = subprocess.run(
        [sys.executable, "-m", "hiwalk.standing", "--robot", str(directory), "--seconds", "0.1"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode == 2
    assert result.stderr.strip().count("\n") == 0
    assert "can: missing required field" in result.stderr
    assert "Traceback" not in result.stderr


def test_the_ankle_balance_is_outside_the_description_hash_and_optional(tmp_path):
    """No policy sees it: retuning it on the robot does not invalidate a policy."""
    shipped = load_robot()
    retuned = load_robot(_broken_copy(tmp_path / "a", lambda d: d["stance_balance"].update(k_angle=0.8)))
    left_out = load_robot(_broken_copy(tmp_path / "b", lambda d: d.pop("stance_balance")))
    assert retuned.stance_balance.k_angle == 0.8 and left_out.stance_balance is None
    assert retuned.description_hash == left_out.description_hash == shipped.description_hash
