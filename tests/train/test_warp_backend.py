"""The MuJoCo Warp backend against MuJoCo's CPU batch, on Warp's CPU device with a few worlds: the same
trajectories from the same state and targets, the same randomised model fields, resets, pushes and restarts alike,
and a short training with `hiwalk-train --backend warp`.

Tolerances: Warp steps in float32, MuJoCo's batch in float64; over 1 s (200 physics steps) of random targets on
randomised Hi robots the two stay within 2e-6 in positions and 1e-4 in velocities (measured by
benchmarks/gpu_throughput.py), so the tests allow 1e-3 (m, rad) and 1e-2 (m/s, rad/s).
"""

import pytest
import torch

pytest.importorskip("mujoco_warp", reason="MuJoCo Warp not installed: pip install 'hiwalk[gpu]'")

from hiwalk.robot import load_robot
from hiwalk.train import cli
from hiwalk.train.backend import MujocoBatchBackend
from hiwalk.train.config import TrainConfig, apply_overrides, control_timing, preset
from hiwalk.train.env import DERIVED_FIELDS, HiWalkEnv
from hiwalk.train.randomization import DomainRandomizer, simulation_model
from hiwalk.train.warp_backend import RANDOMIZED_FIELDS, MujocoWarpBackend

ROBOT = load_robot()
WORLDS = 4
POSITION_TOLERANCE = 1e-3   # m, rad
VELOCITY_TOLERANCE = 1e-2   # m/s, rad/s


@pytest.fixture(scope="session")
def backends():
    """One Warp model (its kernels compiled once for the session) and one MuJoCo batch of the training model."""
    cfg = TrainConfig()
    timing = control_timing(cfg.env, ROBOT)
    model = simulation_model(ROBOT, cfg.randomization, timing.physics_timestep)
    return (MujocoWarpBackend(model, WORLDS, "cpu", DERIVED_FIELDS),
            MujocoBatchBackend(model, WORLDS, 1, "cpu", DERIVED_FIELDS), cfg, timing)


def randomizers(backends, seed: int):
    warp, batch, cfg, timing = backends
    return [DomainRandomizer(cfg.randomization, ROBOT, backend, timing.policy_dt, torch.Generator().manual_seed(seed))
            for backend in (warp, batch)]


def start_both(backends, seed: int) -> torch.Tensor:
    """Both backends restarted from the same randomised robots and initial states; returns the held controls."""
    warp, batch, _, _ = backends
    everyone = torch.arange(WORLDS)
    held = None
    for backend, randomizer in zip((warp, batch), randomizers(backends, seed), strict=True):
        randomizer.randomize(everyone)
        qpos, qvel = randomizer.initial_state(everyone)
        actuated = [int(backend.model.jnt_qposadr[backend.model.actuator_trnid[a, 0]])
                    for a in range(backend.model.nu)]
        held = qpos[:, actuated].clone()
        backend.reset(everyone, qpos, qvel, held)
    return held


def assert_states_agree(warp, batch, when: str) -> None:
    for field, tolerance in (("qpos", POSITION_TOLERANCE), ("qvel", VELOCITY_TOLERANCE)):
        gap = (warp.read(field) - batch.read(field)).abs().max()
        assert gap < tolerance, f"{when}: {field} differs by {float(gap):.2e}"
    for field in ("site_xpos", "xpos", "subtree_com"):
        gap = (warp.read(field) - batch.read(field)).abs().max()
        assert gap < POSITION_TOLERANCE, f"{when}: {field} differs by {float(gap):.2e}"


@pytest.mark.parametrize("targets", ["standing", "random"])
def test_trajectories_agree_over_one_second(backends, targets):
    warp, batch, _, timing = backends
    held = start_both(backends, seed=1)
    generator = torch.Generator().manual_seed(2)
    moved = 0.0
    for step in range(round(1.0 / timing.policy_dt)):
        ctrl = held
        if targets == "random":
            ctrl = held + 0.3 * (torch.rand(held.shape, generator=generator, dtype=held.dtype) - 0.5)
        for backend in (warp, batch):
            backend.set_ctrl(ctrl.float())
            backend.step(timing.decimation)
        assert_states_agree(warp, batch, f"{targets}, policy step {step}")
        moved = max(moved, float((batch.read("qpos")[:, 7:] - held).abs().max()))
    # the joints moved well beyond the tolerance, so that agreeing means something
    assert moved > 20 * POSITION_TOLERANCE
    for field in ("sensordata", "cvel", "cfrc_ext", "actuator_force"):
        scale = float(batch.read(field).abs().max())
        gap = float((warp.read(field) - batch.read(field)).abs().max())
        assert gap < 1e-3 * max(scale, 1.0), f"{field} differs by {gap:.2e} (largest value {scale:.2e})"


def test_each_randomised_field_moves_the_same_way_in_both(backends):
    warp, batch, _, _ = backends
    nominal = {field: batch.model_field(field).clone() for field in RANDOMIZED_FIELDS}
    start_both(backends, seed=3)
    for field in RANDOMIZED_FIELDS:
        in_warp, in_batch = warp.model_field(field), batch.model_field(field)
        assert not torch.equal(in_batch, nominal[field]), f"{field}: the randomisation left it nominal"
        assert torch.allclose(in_warp, in_batch, rtol=1e-6, atol=1e-7), f"{field} differs between backends"
        # each world its own draw: the first two worlds differ where the field was randomised
        assert not torch.equal(in_warp[0], in_warp[1]), f"{field}: the worlds share one value"


def test_torque_limits_follow_the_speed_alike(backends):
    warp_randomizer, batch_randomizer = randomizers(backends, seed=4)
    warp, batch, _, timing = backends
    start_both(backends, seed=4)
    for backend in (warp, batch):
        backend.step(timing.decimation)
    warp_randomizer.limit_torques()
    batch_randomizer.limit_torques()
    assert torch.allclose(warp.model_field("actuator_forcerange"), batch.model_field("actuator_forcerange"),
                          atol=1e-3)


def test_a_reset_restarts_only_its_worlds_and_a_diverged_world_restarts(backends):
    warp, batch, _, timing = backends
    held = start_both(backends, seed=5)
    for backend in (warp, batch):
        backend.step(timing.decimation)
    before = {field: warp.read(field).clone() for field in ("qpos", "actuator_force", "cfrc_ext")}
    again = torch.tensor([2])
    qpos0 = torch.tensor(warp.model.key("default").qpos, dtype=torch.float64)[None]
    for backend in (warp, batch):
        backend.reset(again, qpos0, torch.zeros(1, warp.model.nv, dtype=torch.float64), held[again])
    assert_states_agree(warp, batch, "after resetting world 2")
    others = torch.tensor([0, 1, 3])
    for field, values in before.items():
        assert torch.equal(warp.read(field)[others], values[others]), f"{field} of the other worlds changed"
    assert torch.allclose(warp.read("qpos")[2], qpos0[0].float(), atol=1e-6)

    kick = torch.zeros(1, warp.model.nv, dtype=torch.float64)
    kick[0, 6] = 1e12   # a joint spun beyond MuJoCo's largest value: both restart the world and say so
    for backend in (warp, batch):
        backend.add_qvel(torch.tensor([1]), kick)
        backend.step(1)
    assert warp.unstable().tolist() == batch.unstable().tolist() == [False, True, False, False]
    assert torch.isfinite(warp.read("qpos")).all() and torch.isfinite(warp.read("qvel")).all()
    for backend in (warp, batch):
        backend.reset(torch.tensor([1]), qpos0, torch.zeros(1, warp.model.nv, dtype=torch.float64), held[[1]])
    assert not warp.unstable().any()


def env_config(backend: str) -> TrainConfig:
    # short episodes and frequent pushes, so that 40 policy steps see both
    return apply_overrides(preset("default"), [f"env.backend={backend}", f"env.num_envs={WORLDS}",
                                               "env.episode_length_s=0.3", "randomization.push_interval_s=0.2"])


def test_the_env_resets_and_pushes_alike_on_both_backends(backends):
    envs = [HiWalkEnv(env_config(backend), ROBOT, seed=7) for backend in ("warp", "mujoco_batch")]
    generator = torch.Generator().manual_seed(8)
    resets = pushes = 0
    for step in range(40):
        actions = 0.5 * torch.randn(WORLDS, envs[0].num_actions, generator=generator)
        (warp_obs, warp_reward, warp_done, _), (obs, reward, done, _) = (env.step(actions) for env in envs)
        assert torch.equal(warp_done, done), f"policy step {step}: different episodes ended"
        assert torch.allclose(warp_obs["policy"], obs["policy"], atol=2e-2), f"policy step {step}: observations"
        assert torch.allclose(warp_reward, reward, rtol=1e-2, atol=1e-2), f"policy step {step}: rewards"
        resets += int(done.sum())
        pushes += int((envs[1].randomizer.push_lin_vel.abs().sum(dim=1) > 0).sum())
    assert resets and pushes


def test_hiwalk_train_with_the_warp_backend_trains_two_iterations(tmp_path, capsys):
    tiny = ["env.num_envs=2", "runner.num_steps_per_env=4", "runner.max_iterations=2", "runner.save_interval=1",
            "algorithm.num_mini_batches=1", "algorithm.num_learning_epochs=1", "runner.logger=csv"]
    argv = ["--backend", "warp", "--device", "cpu", "--eager", "--runs-dir", str(tmp_path), "--run-name", "warp",
            *[arg for setting in tiny for arg in ("--set", setting)]]
    assert cli.main(argv) == 0
    assert "[warp] it 2/2" in capsys.readouterr().out
    assert (tmp_path / "warp" / "model_1.pt").exists()
