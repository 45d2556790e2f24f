"""hiwalk-deploy trusts nothing in the policy file: a record that disagrees with robot.yaml, a network that is
not the one stamped, an unpinned digest, nonsense values: each is refused with one line (exit 3) before
anything opens. What it runs, it names (the network digest), and it sends the policy no command outside the
trained ranges and robot.yaml's command limits."""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import onnx
import pytest

from hiwalk.deploy.cli import main
from hiwalk.deploy.cycle_record import STATES
from hiwalk.deploy.loop import LoopConfig
from hiwalk.deploy.session import EXIT_CODES
from hiwalk.deploy.state_machine import State
from hiwalk.deploy.telemetry import read_cycles, read_meta
from hiwalk.policy_file import METADATA_KEY, read_policy_file
from hiwalk.robot import DEFAULT_ROBOT_DIR
from hiwalk.shipped import DEFAULT_POLICY

from .conftest import doctored_policy, private_channels, step_until


def _deploy(policy: Path, runs: Path, *extra: str) -> int:
    return main(["--policy", str(policy), "--mock", "--lockstep", "--can", private_channels(), "--runs",
                 str(runs), "--duration", "1", *extra])


def _one_line_refusal(capsys, code: int, runs: Path, message: str) -> None:
    err = capsys.readouterr().err
    assert code == EXIT_CODES["refused"] == 3, err
    assert message in err and err.count("\n") == 1 and "Traceback" not in err, err
    assert not runs.exists()  # refused before the run folder, the mock or the bus existed


def _set(key: str, value) -> Callable[[dict], None]:
    def change(record: dict) -> None:
        section, _, field = key.rpartition(".")
        (record[section] if section else record)[field] = value
    return change


@pytest.mark.parametrize(("change", "message"), [
    (lambda r: r.update(kp=[5 * k for k in r["kp"]]), "kp differs from robot.yaml at l_hip_pitch (300 vs 60), "),
    (lambda r: r.update(default_joint_pos=[0.0] * 14), "default_joint_pos differs from robot.yaml at l_hip_pitch"),
    (_set("kd", [0.0] * 14), "kd[0]: expected greater than 0, got 0.0"),
    (_set("cycle_time", 1e-9), "cycle_time: expected a gait cycle of 0.04 s (two policy steps) to 10 s"),
    (_set("commands.lin_vel_x", [0.6, -0.3]), "expected [low, high] with low < high, got [0.6, -0.3]"),
    (_set("commands.lin_vel_x", [-5.0, 5.0]),
     "commands.lin_vel_x: trained on [-5, 5], outside robot.yaml command_limits.lin_vel_x [-0.5, 0.8]"),
    (_set("policy_rate_hz", 25.0), "policy rate 25 Hz, the robot runs 50 Hz"),
])
def test_a_doctored_record_is_refused_before_anything_opens(tmp_path, capsys, change, message):
    policy = doctored_policy(DEFAULT_POLICY, tmp_path / "doctored.onnx", change)
    runs = tmp_path / "runs"
    _one_line_refusal(capsys, _deploy(policy, runs, "--command", "0.3,0,0"), runs, message)


def test_a_deeply_nested_record_is_one_line(tmp_path, capsys):
    model = onnx.load(str(DEFAULT_POLICY))
    entry = next(p for p in model.metadata_props if p.key == METADATA_KEY)
    entry.value = entry.value[:-1] + ', "extra": ' + "[" * 50_000 + "]" * 50_000 + "}"
    onnx.save(model, str(tmp_path / "nested.onnx"))
    runs = tmp_path / "runs"
    _one_line_refusal(capsys, _deploy(tmp_path / "nested.onnx", runs), runs, "nested.onnx: bad policy metadata: ")


def test_flipped_weights_are_refused(tmp_path, capsys):
    data = bytearray(DEFAULT_POLICY.read_bytes())
    middle = len(data) // 2
    data[middle:middle + 16] = bytes(b ^ 0xFF for b in data[middle:middle + 16])
    (tmp_path / "corrupted.onnx").write_bytes(bytes(data))
    runs = tmp_path / "runs"
    _one_line_refusal(capsys, _deploy(tmp_path / "corrupted.onnx", runs), runs,
                      "corrupted.onnx: the network's digest")


def _robot_pinning(tmp_path: Path, digests: list[str]) -> Path:
    directory = tmp_path / "hi"
    shutil.copytree(DEFAULT_ROBOT_DIR, directory)
    with (directory / "robot.yaml").open("a") as f:
        f.write(f"\npolicy_digests: {json.dumps(digests)}\n")
    return directory


def test_robot_yaml_and_the_flag_pin_the_policies_allowed(tmp_path, capsys, policy_path):
    shipped = read_policy_file(DEFAULT_POLICY).metadata.network_sha256
    runs = tmp_path / "runs"
    pinned = _robot_pinning(tmp_path, [shipped])
    # the untrained policy fits the description, but it is not the one this robot runs
    _one_line_refusal(capsys, _deploy(policy_path, runs, "--robot", str(pinned)), runs,
                      "is not among robot.yaml policy_digests (1 allowed)")
    _one_line_refusal(capsys, _deploy(DEFAULT_POLICY, runs, "--policy-digest", "ab" * 32), runs,
                      f"network sha256 {shipped}, --policy-digest pins {'ab' * 32}")
    assert _deploy(DEFAULT_POLICY, runs, "--policy-digest", "AB") == EXIT_CODES["usage"]
    assert "--policy-digest: expected 64 lowercase hex digits" in capsys.readouterr().err


def test_the_session_names_the_digest_it_runs(tmp_path, capsys):
    shipped = read_policy_file(DEFAULT_POLICY).metadata.network_sha256
    pinned = _robot_pinning(tmp_path, ["0" * 64, shipped])
    runs = tmp_path / "runs"
    code = _deploy(DEFAULT_POLICY, runs, "--robot", str(pinned), "--policy-digest", shipped)
    assert code == EXIT_CODES["finished"]
    assert f"(network sha256 {shipped})" in capsys.readouterr().out
    [folder] = runs.iterdir()
    assert read_meta(folder)["policy_sha256"] == shipped


def test_commands_reach_the_policy_inside_its_trained_ranges(open_session, tmp_path):
    with open_session(command="5,0.2,-9", loop=LoopConfig(ramp_min_s=0.6, damp_hold_s=0.06)) as session:
        trained = session.policy.metadata.commands  # the untrained policy's: the default preset's ranges
        expected = [trained["lin_vel_x"][1], 0.2, trained["ang_vel_z"][0]]
        assert expected[0] < 5 and expected[2] > -9  # the command is beyond both ranges
        step_until(session, State.WALK)
        for _ in range(5):
            session.loop.step()
        folder = session.folder
    cycles = read_cycles(folder)
    walking = cycles["state"] == STATES.index(State.WALK)
    np.testing.assert_allclose(cycles["command"][walking], np.tile(expected, (walking.sum(), 1)),
                               rtol=1e-6)
