"""robot.yaml's say over policies: the command limits the operator allows and the optional digest pins, each
malformed value refused with one line naming the field."""

from __future__ import annotations

import re

import pytest

from hiwalk.robot import RobotConfigError, load_robot, read_robot

from .test_robot_config_errors import _broken_copy


def test_the_shipped_description_states_its_command_limits_and_pins_nothing():
    robot = load_robot()
    assert robot.command_limits == {"lin_vel_x": (-0.5, 0.8), "lin_vel_y": (-0.4, 0.4), "ang_vel_z": (-1.0, 1.0)}
    assert robot.policy_digests is None


def test_pinned_digests_are_read(tmp_path):
    digests = ["0" * 64, "ab" * 32]
    directory = _broken_copy(tmp_path, lambda d: d.update(policy_digests=digests))
    assert read_robot(directory).policy_digests == tuple(digests)


@pytest.mark.parametrize(("edit", "message"), [
    (lambda d: d.pop("command_limits"), "command_limits: missing required field"),
    (lambda d: d["command_limits"].pop("ang_vel_z"), "command_limits.ang_vel_z: missing required field"),
    (lambda d: d["command_limits"].update(lin_vel_z=[0, 1]), "command_limits.lin_vel_z: unknown field"),
    (lambda d: d["command_limits"].update(lin_vel_x=[0.8, -0.5]),
     "command_limits.lin_vel_x: expected [low, high] with low <= 0 <= high and low < high, got [0.8, -0.5]"),
    (lambda d: d["command_limits"].update(lin_vel_x=[0.2, 0.8]), "command_limits.lin_vel_x: expected [low, high]"),
    (lambda d: d["command_limits"].update(lin_vel_y=[-0.4, float("inf")]),
     "command_limits.lin_vel_y[1]: expected a finite number, got inf"),
    (lambda d: d.update(policy_digests=[]), "policy_digests: expected at least one sha256"),
    (lambda d: d.update(policy_digests=None), "policy_digests: expected at least one sha256"),
    (lambda d: d.update(policy_digests=["ABC"]), "policy_digests[0]: expected a sha256 in 64 lowercase hex digits"),
])
def test_a_bad_field_is_one_line(tmp_path, edit, message):
    directory = _broken_copy(tmp_path, edit)
    with pytest.raises(RobotConfigError, match=re.escape(message)) as caught:
        read_robot(directory)
    assert str(caught.value).startswith(str(directory / "robot.yaml")) and "\n" not in str(caught.value)
