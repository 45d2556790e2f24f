"""The deploy-side policy runtime: recurrent state, batch rows, refusal of wrong files and wrong robots."""

import dataclasses
import json
import subprocess
import sys

import numpy as np
import onnx
import pytest
from rsl_rl.runners import OnPolicyRunner

from hiwalk.policy import (
    OnnxPolicy,
    PolicyFileError,
    PolicyMismatchError,
    check_compatible,
    check_deployable,
    command_bounds,
)
from hiwalk.policy_file import METADATA_KEY, stamp
from hiwalk.robot import load_robot
from hiwalk.train.config import apply_overrides, preset
from hiwalk.train.export import export_policy
from hiwalk.train.null_env import null_env_for
from hiwalk.train.runner import build_train_cfg

from .deploy.conftest import doctored_policy

ROBOT = load_robot()


def export(path, arch: str):
    cfg = apply_overrides(preset("default"), [f"model.arch={arch}", "env.num_envs=4"])
    runner = OnPolicyRunner(null_env_for(cfg, ROBOT), build_train_cfg(cfg, ROBOT), log_dir=None)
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
    liar = doctored_policy(lstm_file, tmp_path / "liar.onnx", lambda record: record.update(obs_dim=795))
    _one_line_file_error(liar, r"maps \['batch', 53\] -> \['batch', 14\] but its metadata says \(batch, 795\)")


def test_the_runtime_does_not_import_torch():
    code = "import sys, hiwalk.policy; sys.exit('torch' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0


def _refusal(metadata, robot=ROBOT, **deployment) -> str:
    with pytest.raises(PolicyMismatchError) as caught:
        check_deployable(metadata, robot, "p.onnx", **deployment)
    assert "\n" not in str(caught.value)
    return str(caught.value)


def test_robot_yaml_decides_gains_and_pose_and_names_each_field_that_differs(lstm_file):
    metadata = OnnxPolicy(lstm_file).metadata
    doctored = dataclasses.replace(metadata, kp=tuple(5 * k for k in metadata.kp),
                                   kd=(*metadata.kd[:-1], metadata.kd[-1] * 2),
                                   default_joint_pos=(*metadata.default_joint_pos[:3], 0.9,
                                                      *metadata.default_joint_pos[4:]))
    message = _refusal(doctored)
    assert "kp differs from robot.yaml at l_hip_pitch (300 vs 60), l_hip_roll (225 vs 45), l_hip_yaw (225 vs " \
           "45) and 11 more" in message
    assert "kd differs from robot.yaml at r_shoulder_pitch (0.6 vs 0.3)" in message
    assert "default_joint_pos differs from robot.yaml at l_knee (0.9 vs 0.5)" in message
    # within the float tolerance a record agrees
    check_compatible(dataclasses.replace(metadata, kp=tuple(k * (1 + 1e-9) for k in metadata.kp)), ROBOT)


def test_trained_command_ranges_must_lie_inside_the_robots_command_limits(lstm_file):
    metadata = OnnxPolicy(lstm_file).metadata
    widened = dataclasses.replace(metadata, commands={**metadata.commands, "lin_vel_x": [-5.0, 5.0]})
    check_compatible(widened, ROBOT)  # the description alone does not decide what the robot may be asked
    assert "commands.lin_vel_x: trained on [-5, 5], outside robot.yaml command_limits.lin_vel_x [-0.5, 0.8]" \
        in _refusal(widened)
    forward_only = dataclasses.replace(metadata, commands={**metadata.commands, "lin_vel_x": [0.1, 0.6]})
    assert "commands.lin_vel_x: trained on [0.1, 0.6], which leaves out 0: a stop command would be clamped" \
        in _refusal(forward_only)
    with pytest.raises(ValueError, match="low < high"):
        dataclasses.replace(metadata, commands={**metadata.commands, "lin_vel_x": [0.6, -0.3]})


def test_commands_are_bounded_by_the_trained_ranges_and_the_robots_limits(lstm_file):
    metadata = OnnxPolicy(lstm_file).metadata  # trained on the default preset's ranges
    trained = metadata.commands
    # robot.yaml narrower than training on vx's both ends and wz's low end, wider on vy's and wz's high end
    assert trained["lin_vel_x"][0] < -0.1 and trained["lin_vel_x"][1] > 0.4 and trained["ang_vel_z"][0] < -0.2
    assert trained["lin_vel_y"][1] < 0.5 and trained["ang_vel_z"][1] < 1.0
    narrow = dataclasses.replace(ROBOT, command_limits={"lin_vel_x": (-0.1, 0.4), "lin_vel_y": (-0.5, 0.5),
                                                        "ang_vel_z": (-0.2, 1.0)})
    low, high = command_bounds(metadata, narrow)
    np.testing.assert_array_equal(low, [-0.1, trained["lin_vel_y"][0], -0.2])
    np.testing.assert_array_equal(high, [0.4, trained["lin_vel_y"][1], trained["ang_vel_z"][1]])


def test_digest_pins_refuse_any_other_network(lstm_file):
    metadata = OnnxPolicy(lstm_file).metadata
    digest = metadata.network_sha256
    other = "0" * 64
    check_deployable(metadata, dataclasses.replace(ROBOT, policy_digests=(other, digest)), pinned=digest)
    assert f"network sha256 {digest} is not among robot.yaml policy_digests (1 allowed)" in _refusal(
        metadata, dataclasses.replace(ROBOT, policy_digests=(other,)))
    assert f"--policy-digest pins {other}" in _refusal(metadata, pinned=other)


def test_a_network_with_other_than_float_inputs_is_refused(tmp_path, lstm_file):
    double = onnx.helper.make_tensor_value_info
    graph = onnx.helper.make_graph([onnx.helper.make_node("Identity", ["obs"], ["actions"])], "double",
                                   [double("obs", onnx.TensorProto.DOUBLE, ["batch", 53])],
                                   [double("actions", onnx.TensorProto.DOUBLE, ["batch", 14])])
    model = onnx.helper.make_model(graph, opset_imports=[onnx.helper.make_opsetid("", 18)])
    record = json.loads(next(p.value for p in onnx.load(str(lstm_file)).metadata_props if p.key == METADATA_KEY))
    stamp(model, record, "double.onnx")
    onnx.save(model, str(tmp_path / "double.onnx"))
    _one_line_file_error(tmp_path / "double.onnx", r"obs is a tensor\(double\), expected a tensor\(float\)")
