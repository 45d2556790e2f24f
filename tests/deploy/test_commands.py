"""Velocity command sources: fixed, scripted (YAML, CSV), keyboard (on a pseudo terminal)."""

from __future__ import annotations

import os
import pty

import numpy as np
import pytest

from hiwalk.deploy.commands import (
    CommandError,
    FixedCommand,
    KeyboardCommand,
    ScriptedCommand,
    command_source,
)
from hiwalk.deploy.console import OperatorRequest
from hiwalk.deploy.state_machine import Event, Schedule, StateMachine


def test_fixed_command_parses_three_numbers():
    assert np.array_equal(command_source("0.3,-0.1,0.2").command(5.0), [0.3, -0.1, 0.2])


@pytest.mark.parametrize("text", ["0.3,0", "a,b,c", "0.3,0,nan", "1,2,3,4"])
def test_a_bad_fixed_command_names_the_option(text):
    with pytest.raises(CommandError, match="--command"):
        FixedCommand.parse(text)


def test_yaml_script_holds_each_row_until_the_next(tmp_path):
    path = tmp_path / "walk.yaml"
    path.write_text("- {time: 1.0, vx: 0.3, vy: 0.0, wz: 0.0}\n- [3.0, 0.0, 0.1, -0.2]\n")
    script = command_source(str(path))
    assert np.array_equal(script.command(0.5), [0, 0, 0])  # before the first row: stand still
    assert np.array_equal(script.command(1.0), [0.3, 0, 0])
    assert np.array_equal(script.command(2.99), [0.3, 0, 0])
    assert np.array_equal(script.command(60.0), [0.0, 0.1, -0.2])


def test_csv_script_reads_the_same_as_yaml(tmp_path):
    (tmp_path / "walk.csv").write_text("time,vx,vy,wz\n0,0.2,0,0\n2.5,0,0,0.4\n")
    script = ScriptedCommand.from_file(tmp_path / "walk.csv")
    assert np.array_equal(script.command(1.0), [0.2, 0, 0])
    assert np.array_equal(script.command(2.5), [0, 0, 0.4])


@pytest.mark.parametrize(("name", "text", "expected"), [
    ("bad.csv", "t,vx,vy,wz\n0,0,0,0\n", "row 1: expected the header"),
    ("bad.csv", "time,vx,vy,wz\n0,0,0\n", "row 2: expected 4 values"),
    ("bad.csv", "time,vx,vy,wz\n1,0,0,0\n0.5,0,0,0\n", "row 3: times must start >= 0 and increase"),
    ("bad.yaml", "- {time: 0, vx: 0, vy: 0}\n", "row 1: expected keys"),
    ("bad.yaml", "- {time: 0, vx: fast, vy: 0, wz: 0}\n", "row 1: vx: expected a valid number, got 'fast'"),
    ("bad.yaml", "- {time: 0, vx: 0.3, vy: 0, wz: 0, vz: 0}\n", "row 1: vz: unknown field"),
    ("bad.yaml", "- {vx: 0.3, vy: 0, wz: 0}\n", "row 1: time: missing required field"),
    ("bad.yaml", "- {time: 0, vx: 0.3, vx: 0.5, vy: 0, wz: 0}\n", "line 1: not valid YAML \\(key 'vx' given twice"),
    ("bad.csv", "time,vx,vy,wz\n0,0,nan,0\n", "row 2: vy: expected a finite number, got 'nan'"),
    ("bad.yaml", "time: 0\n", "expected a list of rows"),
])
def test_a_bad_script_names_file_and_row(tmp_path, name, text, expected):
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(CommandError, match=expected) as error:
        ScriptedCommand.from_file(path)
    assert str(path) in str(error.value)


def test_a_missing_script_is_a_clear_error(tmp_path):
    with pytest.raises(CommandError, match="no such command script"):
        command_source(str(tmp_path / "nothing.yaml"))


def test_keyboard_nudges_the_command_and_passes_operator_requests():
    leader, follower = pty.openpty()
    with os.fdopen(follower, "r") as terminal:
        keys = KeyboardCommand(terminal)
        try:
            os.write(leader, b"wwdq")
            assert np.allclose(keys.command(0.0), [0.2, -0.1, 0.1])
            os.write(leader, b"g x")
            machine = StateMachine(Schedule(), 0.0)
            assert keys.operator_requests(machine, 0.0) == [OperatorRequest(Event.WALK, "operator key"),
                                                             OperatorRequest(Event.END, "operator key")]
            assert np.allclose(keys.command(0.0), [0, 0, 0])  # space: zero command
            assert keys.operator_requests(machine, 0.0) == []
        finally:
            keys.close()


def test_keyboard_needs_a_terminal(tmp_path):
    with (tmp_path / "not-a-tty").open("w+") as stream, pytest.raises(CommandError, match="not a terminal"):
        KeyboardCommand(stream)


@pytest.mark.parametrize(("name", "text"), [
    ("end.yaml", "- {time: 0, vx: 0.3, vy: 0, wz: 0}\n- {time: 4.5}\n"),
    ("end.yaml", "- [0, 0.3, 0, 0]\n- [4.5]\n"),
    ("end.csv", "time,vx,vy,wz\n0,0.3,0,0\n4.5\n"),
])
def test_a_time_alone_ends_the_script(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    script = command_source(str(path))
    assert not script.finished(4.49) and script.finished(4.5)
    assert np.array_equal(script.command(4.49), [0.3, 0, 0])
    assert not command_source("0.3,0,0").finished(1e9)


@pytest.mark.parametrize(("text", "expected"), [
    ("- {time: 1}\n- {time: 2, vx: 0, vy: 0, wz: 0}\n", "row 1: a time alone ends the script"),
    ("- {time: 2, vx: 0, vy: 0, wz: 0}\n- {time: 1}\n", "row 2: times must start >= 0 and increase"),
    ("- {time: 1}\n", "no command rows"),
    ("- {time: 0, vx: true, vy: 0, wz: 0}\n", "row 1: vx: expected a valid number, got True"),
    ("- {time: 0, vx: '0.3', vy: 0, wz: 0}\n", "row 1: vx: expected a valid number, got '0.3'"),
])
def test_a_bad_end_or_value_names_the_row(tmp_path, text, expected):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(CommandError, match=expected):
        ScriptedCommand.from_file(path)


def test_the_driver_zeroes_each_axis_within_the_trained_deadband_after_the_clamp(policy_path, tmp_path):
    from hiwalk.deploy.policy_driver import PolicyDriver
    from hiwalk.observation import ObservationSpec
    from hiwalk.policy import OnnxPolicy

    from .conftest import ROBOT, doctored_policy

    def driver(change) -> PolicyDriver:
        policy = OnnxPolicy(doctored_policy(policy_path, tmp_path / "doctored.onnx", change))
        return PolicyDriver(ROBOT, policy, ObservationSpec.from_dict(policy.metadata.observation))

    banded = driver(lambda record: record["commands"].update(standing_deadband=[0.1, 0.1, 0.2]))
    assert np.array_equal(banded.bound_command(np.array([0.05, -0.09, 0.19])), [0, 0, 0])
    assert np.allclose(banded.bound_command(np.array([0.5, 0.05, -0.3])), [0.5, 0, -0.3])
    assert np.allclose(banded.bound_command(np.array([0.1, -0.1, 0.2])), [0.1, -0.1, 0.2])  # at the edge: kept
    assert np.allclose(banded.bound_command(np.array([9.0, 0.0, 0.0])), [banded.command_high[0], 0, 0])
    # a policy file from before the deadband: small commands pass as they are
    plain = driver(lambda record: record["commands"].pop("standing_deadband"))
    assert np.allclose(plain.bound_command(np.array([0.05, 0.0, 0.0])), [0.05, 0, 0])
