"""The mirrored actor: symmetric by construction, one packed state per robot, in training and in ONNX."""

import numpy as np
import pytest
import torch
from rsl_rl.models import RNNModel
from rsl_rl.utils import resolve_class
from tensordict import TensorDict

from hiwalk.mirror import actor_mirror, joint_mirror
from hiwalk.policy import OnnxPolicy
from hiwalk.robot import load_robot
from hiwalk.train.config import apply_overrides, preset
from hiwalk.train.export import export_policy
from hiwalk.train.models import MirroredRNNModel, ModelSetupError, configured_model_cfgs

ROBOT = load_robot()
JOINTS = joint_mirror(ROBOT.policy_joints)
BATCH, STEPS = 4, 12


def build(arch: str = "lstm", layout: str = "lean", seed: int = 0):
    cfg = apply_overrides(preset("default"), [f"model.arch={arch}", f"observation.layout={layout}"])
    actor_class, kwargs = resolve_class(configured_model_cfgs(cfg, ROBOT)[0])
    torch.manual_seed(seed)
    obs = TensorDict({"policy": torch.zeros(BATCH, cfg.observation.actor_dim)}, batch_size=[BATCH])
    model = actor_class(obs, {"actor": ["policy"]}, "actor", len(ROBOT.policy_joints), **kwargs)
    # a normaliser away from identity, as after training: it must apply to both streams alike
    model.obs_normalizer._mean.uniform_(-0.5, 0.5)
    model.obs_normalizer._std.uniform_(0.5, 2.0)
    return model.eval(), cfg, actor_mirror(cfg.observation, JOINTS)


def rollout(model, sequence: torch.Tensor) -> torch.Tensor:
    model.reset()
    with torch.no_grad():
        return torch.stack([model(TensorDict({"policy": obs}, batch_size=[BATCH])) for obs in sequence])


@pytest.mark.parametrize("arch", ["lstm", "gru"])
def test_the_mirrored_world_gets_the_mirrored_actions_at_every_step(arch):
    model, cfg, obs_mirror = build(arch)
    assert isinstance(model, MirroredRNNModel)
    sequence = torch.randn(STEPS, BATCH, cfg.observation.actor_dim)
    actions = rollout(model, sequence)
    torch.testing.assert_close(rollout(model, obs_mirror(torch, sequence)), JOINTS(torch, actions))
    plain = RNNModel.forward(model, TensorDict({"policy": sequence[0]}, batch_size=[BATCH]))  # one stream alone
    model.reset()
    assert not torch.allclose(JOINTS(torch, plain), plain, atol=1e-3)  # so the symmetry is not trivial


def test_its_state_is_both_streams_side_by_side_and_done_robots_restart_from_zero():
    model, cfg, _ = build()
    model.reset()
    with torch.no_grad():
        model(TensorDict({"policy": torch.randn(BATCH, cfg.observation.actor_dim)}, batch_size=[BATCH]))
    hidden, cell = model.get_hidden_state()
    assert hidden.shape == cell.shape == (1, BATCH, 256)
    model.reset(torch.tensor([1, 0, 0, 1]))
    hidden, _ = model.get_hidden_state()
    assert hidden[:, [0, 3]].abs().max() == 0
    assert hidden[:, 1, :128].abs().max() > 0 and hidden[:, 1, 128:].abs().max() > 0


def test_a_padded_mini_batch_gives_what_the_rollout_gave():
    """PPO's update re-runs stored trajectories from their stored states: the mirror must agree with itself."""
    model, cfg, _ = build()
    sequence = torch.randn(STEPS, BATCH, cfg.observation.actor_dim)
    actions = rollout(model, sequence[:5])
    with torch.no_grad():
        state = model.get_hidden_state()
        later = torch.stack([model(TensorDict({"policy": o}, batch_size=[BATCH])) for o in sequence[5:]])
        batched = model(TensorDict({"policy": sequence[5:]}, batch_size=[STEPS - 5, BATCH]),
                        masks=torch.ones(STEPS - 5, BATCH, dtype=torch.bool), hidden_state=state)
    torch.testing.assert_close(batched, later)
    assert actions.shape == (5, BATCH, 14)


def test_the_onnx_file_is_the_mirrored_actor_with_its_packed_state(tmp_path):
    model, cfg, obs_mirror = build("lstm", "paper")
    export_policy(model, cfg, ROBOT, tmp_path / "policy.onnx")  # parity checked against torch on export
    policy = OnnxPolicy(tmp_path / "policy.onnx", batch_size=BATCH)
    sequence = np.random.default_rng(0).normal(size=(STEPS, BATCH, 795)).astype(np.float32)
    actions = np.stack([policy(obs) for obs in sequence])
    policy.reset()
    mirrored = np.stack([policy(obs) for obs in obs_mirror(np, sequence)])
    np.testing.assert_allclose(mirrored, JOINTS(np, actions), atol=1e-5)


def test_an_unmirrored_checkpoint_loads_into_the_mirrored_actor():
    """The weights are one network's: an older run's checkpoint continues under the mirror."""
    model, cfg, _ = build()
    plain_class, kwargs = resolve_class(configured_model_cfgs(
        apply_overrides(cfg, ["model.mirror=false"]), ROBOT)[0])
    plain = plain_class(TensorDict({"policy": torch.zeros(1, 53)}, batch_size=[1]), {"actor": ["policy"]},
                        "actor", 14, **kwargs)
    assert type(plain) is RNNModel
    model.load_state_dict(plain.state_dict())
    torch.testing.assert_close(model.rnn.rnn.weight_ih_l0, plain.rnn.rnn.weight_ih_l0)


def test_torchscript_export_is_refused_rather_than_dropping_the_mirror():
    model, _, _ = build()
    with pytest.raises(NotImplementedError, match="exports to ONNX"):
        model.as_jit()


def test_a_mirror_the_wrong_size_is_refused():
    _, cfg, _ = build()
    kwargs = resolve_class(configured_model_cfgs(cfg, ROBOT)[0])[1]
    kwargs["obs_mirror_index"] = kwargs["obs_mirror_index"][:-1]
    with pytest.raises(ModelSetupError, match=r"model\.mirror: a mirror of 52 observation and 14 action values"):
        MirroredRNNModel(TensorDict({"policy": torch.zeros(1, 53)}, batch_size=[1]), {"actor": ["policy"]},
                         "actor", 14, **kwargs)
