"""The deploy-side policy runtime: recurrent state, batch rows, refusal of wrong files and wrong robots."""

import dataclasses
import json
import subprocess
import sys

import numpy as np
import onnx
import pytest
from rsl_rl.runners import OnPolicyRunner

from hiwalk.export import export_policy
from hiwalk.policy import (
    METADATA_KEY,
    OnnxPolicy,
    PolicyFileError,
    PolicyMetadata,
    PolicyMismatchError,
    check_compatible,
)
from hiwalk.robot import load_robot
from hiwalk.train.config import apply_overrides, preset
from hiwalk.train.null_env import null_env_for
from hiwalk.train.runner import build_train_cfg

ROBOT = load_robot()


def export(path, arch: str):
    cfg = apply_overrides(preset("default"), [f"model.arch={arch}", "env.num_envs=4"])
    runner = OnPolicyRunner(null_env_for(cfg, ROBOT), build_train_cfg(cfg), log_dir=None)
    export_policy(runner, cfg, ROBOT, path, check=False)
    return path


@pytest.fixture(scope="module")
def lstm_file(tmp_path_factory):
    return export(tmp_path_factory.mktemp("policy") / "lstm.onnx", "lstm")


@pytest.fixture
def obs():
    return np.random.default_rng(0).normal(size=53).astype(np.float32)


def test_lstm_state_is_carried_between_calls_and_reset_restores_it(lstm_file, obs):
    policy = OnnxPolicy(lstm_file)
    assert policy.is_recurrent
    first, second = policy(obs), policy(obs)
    assert first.shape == (14,) and first.dtype == np.float32
    assert np.abs(second - first).max() > 1e-4  # same input, different memory
    policy.reset()
    np.testing.assert_array_equal(policy(obs), first)
    policy.reset()  # after an odd number of calls as after an even one
    np.testing.assert_array_equal(policy(obs), first)
    np.testing.assert_array_equal(policy(obs), second)


def test_warming_leaves_the_memory_and_the_last_action_as_they_were(lstm_file, obs):
    plain, warmed = OnnxPolicy(lstm_file), OnnxPolicy(lstm_file)
    expected = [plain(obs * k) for k in (1.0, -0.5, 2.0)]
    got = []
    for k in (1.0, -0.5, 2.0):
        warmed.warm()
        action = warmed(obs * k)
        warmed.warm()
        got.append(action)
    np.testing.assert_array_equal(np.stack(got), np.stack(expected))


def test_a_stateless_policy_answers_the_same_input_the_same(tmp_path, obs):
    policy = OnnxPolicy(export(tmp_path / "mlp.onnx", "mlp"))
    assert not policy.is_recurrent
    np.testing.assert_array_equal(policy(obs), policy(obs))


def test_batch_rows_keep_separate_state_and_reset_one_row(lstm_file):
    rows = np.random.default_rng(1).normal(size=(3, 53)).astype(np.float32)
    batch, singles = OnnxPolicy(lstm_file, batch_size=3), [OnnxPolicy(lstm_file) for _ in range(3)]
    for _ in range(2):
        together = batch(rows)
        apart = np.stack([single(row) for single, row in zip(singles, rows, strict=True)])
        np.testing.assert_allclose(together, apart, atol=1e-6)
    batch.reset([1])
    singles[1].reset()
    apart = np.stack([single(row) for single, row in zip(singles, rows, strict=True)])
    np.testing.assert_allclose(batch(rows), apart, atol=1e-6)


def test_a_wrong_observation_shape_is_refused_naming_the_file(lstm_file):
    with pytest.raises(ValueError, match=r"lstm.onnx: expected an observation of shape \(53,\).*\(50,\)"):
        OnnxPolicy(lstm_file)(np.zeros(50))


def test_the_policy_fits_the_robot_it_was_trained_for(lstm_file):
    check_compatible(OnnxPolicy(lstm_file).metadata, ROBOT)


def _robot_with(joint_changes: dict[str, dict], **robot_changes):
    joints = tuple(dataclasses.replace(j, **joint_changes.get(j.name, {})) for j in ROBOT.joints)
    return dataclasses.replace(ROBOT, joints=joints, **robot_changes)


def test_another_description_is_refused(lstm_file):
    stiffer = _robot_with({"l_knee": {"kp": 80.0}})
    with pytest.raises(PolicyMismatchError, match=r"lstm.onnx: does not fit robot hi .*description hash"):
        check_compatible(OnnxPolicy(lstm_file).metadata, stiffer, where=lstm_file)


def test_another_joint_order_is_refused_naming_the_first_difference(lstm_file):
    swapped = _robot_with({"l_hip_pitch": {"policy_index": 1}, "l_hip_roll": {"policy_index": 0}})
    with pytest.raises(PolicyMismatchError, match="joint order differs at action 0: policy 'l_hip_pitch', "
                                                  "robot 'l_hip_roll'"):
        check_compatible(OnnxPolicy(lstm_file).metadata, swapped)


def test_another_control_rate_is_refused(lstm_file):
    with pytest.raises(PolicyMismatchError, match="policy rate 50 Hz, the robot runs 100 Hz"):
        check_compatible(OnnxPolicy(lstm_file).metadata, _robot_with({}, policy_rate_hz=100.0))


def test_an_observation_spec_that_builds_another_size_is_refused(lstm_file):
    metadata = OnnxPolicy(lstm_file).metadata
    stacked = dataclasses.replace(metadata, observation={**metadata.observation, "actor_frames": 15})
    with pytest.raises(PolicyMismatchError, match=r"takes 53 observation values, .* spec builds 795"):
        check_compatible(stacked, ROBOT)


def test_metadata_json_round_trips_and_names_a_bad_field(lstm_file):
    metadata = OnnxPolicy(lstm_file).metadata
    assert PolicyMetadata.from_json(metadata.to_json()) == metadata
    data = json.loads(metadata.to_json())
    with pytest.raises(ValueError, match="kp: expected a list of 14 numbers"):
        PolicyMetadata.from_json(json.dumps({**data, "kp": data["kp"][:3]}))
    with pytest.raises(ValueError, match="format: expected 'hiwalk-policy/1'"):
        PolicyMetadata.from_json(json.dumps({**data, "format": "other/2"}))


def _one_line_file_error(path, match):
    with pytest.raises(PolicyFileError, match=match) as caught:
        OnnxPolicy(path)
    assert str(path) in str(caught.value) and "\n" not in str(caught.value)


def test_files_that_are_not_our_policies_are_refused_in_one_line(tmp_path, lstm_file):
    _one_line_file_error(tmp_path / "missing.onnx", "no such file")
    (tmp_path / "text.onnx").write_text("not a model")
    _one_line_file_error(tmp_path / "text.onnx", "not a loadable ONNX model")
    model = onnx.load(str(lstm_file))
    del model.metadata_props[:]
    onnx.save(model, str(tmp_path / "bare.onnx"))
    _one_line_file_error(tmp_path / "bare.onnx", f"without '{METADATA_KEY}' metadata")
    entry = model.metadata_props.add()
    entry.key, entry.value = METADATA_KEY, "{broken"
    onnx.save(model, str(tmp_path / "broken.onnx"))
    _one_line_file_error(tmp_path / "broken.onnx", "bad policy metadata")


def test_a_graph_that_contradicts_its_metadata_is_refused(tmp_path, lstm_file):
    model = onnx.load(str(lstm_file))
    data = json.loads(model.metadata_props[0].value)
    model.metadata_props[0].value = json.dumps({**data, "obs_dim": 795})
    onnx.save(model, str(tmp_path / "liar.onnx"))
    _one_line_file_error(tmp_path / "liar.onnx", "maps 53 -> 14 values but its metadata says 795 -> 14")


def test_the_runtime_does_not_import_torch():
    code = "import sys, hiwalk.policy; sys.exit('torch' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0
