"""hiwalk-train --init-policy: the actor from a policy file, checked against the config; the critic's warm-up."""

import hashlib
import json

import numpy as np
import onnx
import pytest
import torch
import yaml
from rsl_rl.runners import OnPolicyRunner
from rsl_rl.utils import resolve_class
from tensordict import TensorDict

from hiwalk.policy import OnnxPolicy, read_metadata
from hiwalk.policy_file import METADATA_KEY, stamp
from hiwalk.robot import load_robot
from hiwalk.train import cli
from hiwalk.train.config import apply_overrides, preset
from hiwalk.train.export import export_policy
from hiwalk.train.init_policy import load_actor, read_init_policy
from hiwalk.train.models import configured_model_cfgs
from hiwalk.train.null_env import null_env_for
from hiwalk.train.runner import build_train_cfg

ROBOT = load_robot()
SMALL = ["env.num_envs=6", "runner.num_steps_per_env=5", "algorithm.num_mini_batches=2",
         "algorithm.num_learning_epochs=1"]


def small_cfg(*extra: str):
    return apply_overrides(preset("default"), [*SMALL, *extra])


def policy_file(tmp_path, cfg, name="policy.onnx"):
    """A policy after one PPO iteration on the zero-cost env: trained weights, a non-trivial normaliser."""
    torch.manual_seed(0)
    runner = OnPolicyRunner(null_env_for(cfg, ROBOT), build_train_cfg(cfg, ROBOT), log_dir=None)
    runner.learn(1)
    path = tmp_path / name
    export_policy(runner, cfg, ROBOT, path, iteration=1, env_steps=30)
    return path


def fresh_actor(cfg, seed=1):
    torch.manual_seed(seed)
    actor_class, actor_cfg = resolve_class(configured_model_cfgs(cfg, ROBOT)[0])
    obs = TensorDict({"policy": torch.zeros(1, cfg.observation.actor_dim)}, batch_size=[1])
    return actor_class(obs, {"actor": ["policy"]}, "actor", len(ROBOT.policy_joints), **actor_cfg)


def largest_action_difference(actor, path, steps=20, batch=2):
    """The actor and the ONNX file on one random observation sequence, each carrying its recurrent state."""
    policy = OnnxPolicy(path, batch_size=batch)
    generator = torch.Generator().manual_seed(7)
    actor.eval()
    actor.reset()
    worst = 0.0
    with torch.inference_mode():
        for _ in range(steps):
            obs = 3.0 * torch.randn(batch, actor.obs_dim, generator=generator)
            expected = policy(obs.numpy())
            got = actor(TensorDict({"policy": obs}, batch_size=[batch])).numpy()
            worst = max(worst, float(np.abs(got - expected).max()))
    return worst


@pytest.mark.parametrize("extra", [(), ("model.arch=gru", "model.mirror=false")], ids=["lstm-mirrored", "gru"])
def test_the_loaded_actor_acts_as_the_file_does(tmp_path, extra):
    cfg = small_cfg(*extra)
    path = policy_file(tmp_path, cfg)
    actor = fresh_actor(cfg)
    assert largest_action_difference(actor, path) > 1e-2  # a fresh actor is another policy
    init = read_init_policy(path, cfg, ROBOT)
    load_actor(actor, init, noise_std=0.3)
    assert largest_action_difference(actor, path) <= 1e-5
    assert torch.allclose(actor.distribution.std_param, torch.full((len(ROBOT.policy_joints),), 0.3))
    assert int(actor.obs_normalizer.count) == 30  # the file's env_steps: the statistics move as slowly as then


def with_other_description(path):
    model = onnx.load(str(path))
    record = json.loads(next(p.value for p in model.metadata_props if p.key == METADATA_KEY))
    for name in ("format", "network_sha256"):
        record.pop(name)
    stamp(model, {**record, "description_hash": "0123456789abcdef"}, path)
    onnx.save(model, str(path))
    return path


@pytest.mark.parametrize(("settings", "differs"), [
    (["model.rnn_hidden_dim=64"], "model.rnn_hidden_dim"),
    (["model.actor_hidden_dims=[128, 128]"], "model.actor_hidden_dims"),
    (["model.mirror=false"], "model.mirror"),
    (["model.activation=tanh"], "model.activation"),
    (["observation.layout=paper"], "observation.layout"),
    (["observation.scales.joint_vel=0.1"], "observation.scales"),
    ([], "robot description 0123456789abcdef"),
])
def test_a_file_that_does_not_fit_the_config_is_refused_in_one_line(tmp_path, capsys, settings, differs):
    path = policy_file(tmp_path, small_cfg())
    if not settings:
        with_other_description(path)
    args = ["--init-policy", str(path), "--runs-dir", str(tmp_path / "runs"), "--run-name", "ft"]
    with pytest.raises(SystemExit) as exit_:
        cli.main([*args, *(f"--set={s}" for s in [*SMALL, *settings])])
    assert exit_.value.code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1
    assert f"--init-policy {path}" in lines[0] and differs in lines[0]
    assert not (tmp_path / "runs").exists()


def actor_state(runner):
    return {k: v.clone() for k, v in runner.alg.get_policy().state_dict().items()}


def test_the_warm_up_trains_the_critic_alone_then_ppo_trains_both():
    cfg = small_cfg("init.critic_warmup_iterations=2")
    cfg = apply_overrides(cfg, ["init.policy=policy.onnx", f"init.policy_sha256={'a' * 64}"])
    torch.manual_seed(0)
    runner = OnPolicyRunner(null_env_for(cfg, ROBOT), build_train_cfg(cfg, ROBOT), log_dir=None)
    actor, critic = actor_state(runner), {k: v.clone() for k, v in runner.alg.critic.state_dict().items()}
    learning_rate = runner.alg.learning_rate
    runner.learn(2)
    after = actor_state(runner)
    assert all(torch.equal(actor[k], after[k]) for k in actor)  # parameters, noise and normaliser alike
    assert any(not torch.equal(critic[k], v) for k, v in runner.alg.critic.state_dict().items())
    assert runner.alg.learning_rate == learning_rate
    runner.learn(1)
    assert any(not torch.equal(after[k], v) for k, v in actor_state(runner).items())


def test_a_fine_tune_records_the_file_it_started_from(tmp_path, null_training_env):
    path = policy_file(tmp_path, small_cfg())
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    code = cli.main(["--init-policy", str(path), "--runs-dir", str(tmp_path / "runs"), "--run-name", "ft",
                     "--max-iterations", "3", "--eager", *(f"--set={s}" for s in SMALL),
                     "--set=init.critic_warmup_iterations=2"])
    assert code == 0
    run = tmp_path / "runs" / "ft"
    config = yaml.safe_load((run / "config.yaml").read_text())
    assert config["init"]["policy"] == str(path) and config["init"]["policy_sha256"] == digest
    assert read_metadata(run / "latest.onnx").init_policy_sha256 == digest
