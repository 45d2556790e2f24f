"""The four network families build through rsl-rl, learn, and the temporal CNN convolves along time."""

import pytest
import torch
from rsl_rl.runners import OnPolicyRunner
from tensordict import TensorDict

from hiwalk.robot import load_robot
from hiwalk.train.config import ConfigError, apply_overrides, preset
from hiwalk.train.models import CNN1DModel, ModelSetupError, model_cfgs
from hiwalk.train.null_env import null_env_for
from hiwalk.train.runner import build_train_cfg

ROBOT = load_robot()


def tiny(arch: str, layout: str, *extra: str):
    return apply_overrides(preset("default"), [
        f"model.arch={arch}", f"observation.layout={layout}", "env.num_envs=8", "runner.num_steps_per_env=6",
        "algorithm.num_mini_batches=2", "algorithm.num_learning_epochs=1", *extra])


def runner_for(cfg) -> OnPolicyRunner:
    return OnPolicyRunner(null_env_for(cfg, ROBOT), build_train_cfg(cfg, ROBOT), log_dir=None)


@pytest.mark.parametrize(("arch", "layout", "extra", "actor_class", "recurrent"), [
    ("lstm", "lean", (), "MirroredRNNModel", True),
    ("gru", "lean", (), "MirroredRNNModel", True),
    ("lstm", "lean", ("model.mirror=false",), "RNNModel", True),
    ("mlp", "lean", (), "MLPModel", False),
    ("cnn1d", "paper", (), "CNN1DModel", False),
    ("lstm", "paper", (), "MirroredRNNModel", True),
])
def test_each_arch_builds_and_one_update_changes_both_networks(arch, layout, extra, actor_class, recurrent):
    runner = runner_for(tiny(arch, layout, *extra))
    actor, critic = runner.alg.actor, runner.alg.critic
    assert type(actor).__name__ == actor_class and actor.is_recurrent == recurrent
    if arch in ("lstm", "gru"):
        assert actor.rnn.rnn.hidden_size == 128 and actor.rnn.rnn.mode == arch.upper()
    before = [p.detach().clone() for p in (*actor.parameters(), *critic.parameters())]
    runner.learn(1)
    after = list((*actor.parameters(), *critic.parameters()))
    assert any(not torch.equal(b, a) for b, a in zip(before, after, strict=True))
    assert all(torch.isfinite(a).all() for a in after)


def test_layouts_give_the_paper_and_lean_input_sizes():
    paper = runner_for(tiny("lstm", "paper"))
    lean = runner_for(tiny("lstm", "lean"))
    assert (paper.alg.actor.obs_dim, paper.alg.critic.obs_dim) == (795, 276)
    assert (lean.alg.actor.obs_dim, lean.alg.critic.obs_dim) == (53, 92)


def test_critic_temporal_off_gives_a_recurrent_actor_an_mlp_critic():
    runner = runner_for(tiny("lstm", "lean", "model.critic_temporal=false"))
    assert runner.alg.actor.is_recurrent and not runner.alg.critic.is_recurrent
    runner.learn(1)  # recurrent actor batches with a flat critic: rsl-rl unpads for the critic


def test_cnn1d_critic_keeps_the_convolutions_its_three_frames_allow():
    _, critic = model_cfgs("cnn1d", actor_frames=15, critic_frames=3, conv_channels=(32, 32), kernel_size=3)
    assert critic["conv_channels"] == [32]
    _, flat = model_cfgs("cnn1d", actor_frames=15, critic_frames=1)
    assert flat["class_name"] == "MLPModel"


def test_cnn1d_convolves_along_time_not_across_values():
    frames, dim = 15, 53
    obs = TensorDict({"policy": torch.zeros(1, frames * dim)}, batch_size=[1])
    model = CNN1DModel(obs, {"actor": ["policy"]}, "actor", 14, frames=frames, conv_channels=(8,),
                       kernel_size=3)
    history = torch.randn(1, frames, dim)
    shifted = torch.cat([history[:, 1:], torch.randn(1, 1, dim)], dim=1)  # one newer frame pushed in
    with torch.no_grad():
        features = model.conv.layers[:-1](history.transpose(1, 2))
        features_shifted = model.conv.layers[:-1](shifted.transpose(1, 2))
        latent = model.get_latent(TensorDict({"policy": history.reshape(1, -1)}, batch_size=[1]))
    # The same frames at the same relative place give the same features, one time step earlier.
    torch.testing.assert_close(features_shifted[..., :-1], features[..., 1:])
    torch.testing.assert_close(latent, features.reshape(1, -1))


def test_cnn1d_needs_a_frame_history():
    with pytest.raises(ModelSetupError, match=r"model.arch: cnn1d .* 1 frame\(s\)"):
        build_train_cfg(tiny("cnn1d", "lean"), ROBOT)
    with pytest.raises(ModelSetupError, match=r"model\.kernel_size"):
        build_train_cfg(tiny("cnn1d", "paper", "model.kernel_size=1"), ROBOT)


def test_more_recurrent_mini_batches_than_environments_is_refused():
    with pytest.raises(ConfigError, match=r"algorithm\.num_mini_batches: 16 .* 8"):
        build_train_cfg(tiny("lstm", "lean", "algorithm.num_mini_batches=16"), ROBOT)
    build_train_cfg(tiny("mlp", "lean", "algorithm.num_mini_batches=16"), ROBOT)  # flat batches split 48 samples


@pytest.mark.filterwarnings("ignore:`torch.jit.script` is deprecated:DeprecationWarning")
def test_cnn1d_scripts_for_torchscript_like_rsl_rl_models():
    obs = TensorDict({"policy": torch.randn(3, 15 * 53)}, batch_size=[3])
    model = CNN1DModel(obs, {"actor": ["policy"]}, "actor", 14, frames=15,
                       distribution_cfg={"class_name": "GaussianDistribution"})
    scripted = torch.jit.script(model.as_jit())
    torch.testing.assert_close(scripted(obs["policy"]), model(obs))
