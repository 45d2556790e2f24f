"""ONNX export: one file, state as explicit inputs/outputs, normaliser inside, torch parity, metadata."""

import os

import numpy as np
import onnx
import pytest
import torch
from rsl_rl.runners import OnPolicyRunner
from tensordict import TensorDict

from hiwalk.observation import ObservationSpec
from hiwalk.policy import OnnxPolicy, PolicyMismatchError, check_compatible, read_metadata
from hiwalk.policy_file import FORMAT, METADATA_KEY, network_digest
from hiwalk.robot import load_robot
from hiwalk.train.config import TrainConfig, apply_overrides, preset
from hiwalk.train.export import PARITY_TOLERANCE, ExportParityError, check_parity, export_policy
from hiwalk.train.null_env import null_env_for
from hiwalk.train.runner import build_train_cfg

ROBOT = load_robot()


def trained(arch: str, layout: str, *extra: str, seed: int = 0):
    """A runner after one PPO iteration on the zero-cost env (updated weights, non-trivial normaliser)."""
    cfg = apply_overrides(preset("default"), [
        f"model.arch={arch}", f"observation.layout={layout}", "env.num_envs=6", "runner.num_steps_per_env=5",
        "algorithm.num_mini_batches=2", "algorithm.num_learning_epochs=1", *extra])
    torch.manual_seed(seed)
    runner = OnPolicyRunner(null_env_for(cfg, ROBOT, seed=seed), build_train_cfg(cfg, ROBOT), log_dir=None)
    runner.learn(1)
    return runner, cfg


@pytest.mark.parametrize(("arch", "layout", "inputs", "outputs"), [
    ("lstm", "lean", ["obs", "h_in", "c_in"], ["actions", "h_out", "c_out"]),
    ("gru", "lean", ["obs", "h_in"], ["actions", "h_out"]),
    ("mlp", "lean", ["obs"], ["actions"]),
    ("cnn1d", "paper", ["obs"], ["actions"]),
    ("lstm", "paper", ["obs", "h_in", "c_in"], ["actions", "h_out", "c_out"]),
])
def test_export_is_one_file_with_explicit_state_and_matches_torch(tmp_path, arch, layout, inputs, outputs):
    runner, cfg = trained(arch, layout)
    path = tmp_path / "policy.onnx"
    export_policy(runner, cfg, ROBOT, path, iteration=1, env_steps=30)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["policy.onnx"]  # no .onnx.data, no partial file
    model = onnx.load(str(path))
    assert [i.name for i in model.graph.input] == inputs
    assert [o.name for o in model.graph.output] == outputs
    assert check_parity(runner.alg.get_policy(), path, steps=30, batch=4, seed=3) <= PARITY_TOLERANCE


def test_the_observation_normaliser_is_inside_the_graph(tmp_path):
    runner, cfg = trained("lstm", "lean")
    actor = runner.alg.get_policy()
    actor.obs_normalizer._mean.fill_(2.0)
    actor.obs_normalizer._std.fill_(4.0)
    export_policy(runner, cfg, ROBOT, tmp_path / "p.onnx")
    obs = torch.randn(1, actor.obs_dim)
    actor.eval()
    actor.reset()
    with torch.inference_mode():
        normalised = actor(TensorDict({"policy": obs}, batch_size=[1])).numpy()[0]
    onnx_actions = OnnxPolicy(tmp_path / "p.onnx")(obs.numpy()[0])
    np.testing.assert_allclose(onnx_actions, normalised, atol=PARITY_TOLERANCE)
    actor.obs_normalizer._mean.zero_()
    actor.obs_normalizer._std.fill_(1.0)
    actor.reset()
    with torch.inference_mode():
        raw = actor(TensorDict({"policy": obs}, batch_size=[1])).numpy()[0]
    assert np.abs(raw - normalised).max() > 1e-3  # the normaliser matters, so the match above means it is in


def test_parity_check_catches_a_file_from_another_actor(tmp_path):
    runner, cfg = trained("lstm", "lean", seed=0)
    other, _ = trained("lstm", "lean", seed=1)
    export_policy(other, cfg, ROBOT, tmp_path / "other.onnx")
    with pytest.raises(ExportParityError, match=r"other\.onnx: ONNX differs from the torch actor"):
        check_parity(runner.alg.get_policy(), tmp_path / "other.onnx")


def test_parity_check_leaves_the_training_rollout_state_alone(tmp_path):
    runner, cfg = trained("lstm", "lean")
    actor = runner.alg.get_policy()
    state = tuple(s.clone() for s in actor.get_hidden_state())
    export_policy(runner, cfg, ROBOT, tmp_path / "p.onnx")
    assert all(torch.equal(a, b) for a, b in zip(state, actor.get_hidden_state(), strict=True))
    assert actor.training


def test_metadata_binds_the_file_to_robot_and_training_config(tmp_path):
    runner, cfg = trained("gru", "lean", "env.action_scale=0.3", "gait.cycle_time=0.6", "gait.standing_clock=runs")
    written = export_policy(runner, cfg, ROBOT, tmp_path / "p.onnx", iteration=7, env_steps=210)
    metadata = read_metadata(tmp_path / "p.onnx")
    assert metadata == written
    assert metadata.joint_names == ROBOT.policy_joint_names
    assert metadata.description_hash == ROBOT.description_hash
    joints = ROBOT.policy_joints
    np.testing.assert_allclose(metadata.default_joint_pos, ROBOT.array("default_position", joints))
    np.testing.assert_allclose(metadata.kp, ROBOT.array("kp", joints))
    assert (metadata.action_scale, metadata.cycle_time, metadata.arch) == (0.3, 0.6, "gru")
    assert (metadata.iteration, metadata.env_steps, metadata.obs_dim, metadata.action_dim) == (7, 210, 53, 14)
    assert ObservationSpec.from_dict(metadata.observation) == cfg.observation
    assert metadata.commands["lin_vel_x"] == list(cfg.commands.lin_vel_x)
    # what evaluation rebuilds the training environment from
    assert metadata.gait == {"left_leg": cfg.gait.left_leg, "right_leg": cfg.gait.right_leg, "arms": cfg.gait.arms,
                             "standing_clock": "runs"}
    assert TrainConfig.from_dict({"randomization": metadata.randomization}).randomization == cfg.randomization
    model = onnx.load(str(tmp_path / "p.onnx"))
    assert [p.key for p in model.metadata_props] == [METADATA_KEY]
    assert metadata.format == FORMAT and metadata.network_sha256 == network_digest(model)  # the network written
    check_compatible(metadata, ROBOT)


def test_a_policy_trained_at_another_rate_is_refused_for_this_robot(tmp_path):
    runner, cfg = trained("mlp", "lean", "env.policy_rate_hz=25")
    metadata = export_policy(runner, cfg, ROBOT, tmp_path / "p.onnx")
    assert metadata.policy_rate_hz == 25
    with pytest.raises(PolicyMismatchError, match="policy rate 25 Hz, the robot runs 50 Hz"):
        check_compatible(metadata, ROBOT)


def test_export_replaces_an_existing_file(tmp_path):
    first, cfg = trained("mlp", "lean", seed=0)
    second, _ = trained("mlp", "lean", seed=1)
    export_policy(first, cfg, ROBOT, tmp_path / "p.onnx", iteration=1)
    export_policy(second, cfg, ROBOT, tmp_path / "p.onnx", iteration=2)
    assert read_metadata(tmp_path / "p.onnx").iteration == 2
    check_parity(second.alg.get_policy(), tmp_path / "p.onnx")


def test_a_failed_parity_check_leaves_no_file(tmp_path, monkeypatch):
    runner, cfg = trained("mlp", "lean")
    monkeypatch.setattr("hiwalk.train.export.PARITY_TOLERANCE", -1.0)  # nothing can pass
    with pytest.raises(ExportParityError):
        export_policy(runner, cfg, ROBOT, tmp_path / "p.onnx")
    assert list(tmp_path.iterdir()) == []



def test_an_export_leaves_the_side_files_of_other_writers_alone(tmp_path):
    """Two evaluations exporting one checkpoint at once (two processes) each write their own side file: another
    process's, half written, is neither overwritten nor removed, and the export is whole."""
    runner, cfg = trained("mlp", "lean")
    others = [tmp_path / ".p.onnx.partial", tmp_path / f".p.onnx.{os.getpid() + 1}.partial"]
    for other in others:
        other.write_bytes(b"another writer's half file")
    export_policy(runner, cfg, ROBOT, tmp_path / "p.onnx", iteration=1)
    check_parity(runner.alg.get_policy(), tmp_path / "p.onnx")
    assert all(other.read_bytes() == b"another writer's half file" for other in others)
    assert sorted(tmp_path.iterdir()) == sorted([*others, tmp_path / "p.onnx"])
