"""HiWalkEnv as rsl-rl sees it: shapes, what the observations read, actions to targets, resets, time-outs."""

from __future__ import annotations

import math

import pytest
import torch
from rsl_rl.env import VecEnv
from rsl_rl.utils import check_nan

from hiwalk.observation import ACTOR_TERMS, ObservationSpec, quat_to_rpy
from hiwalk.robot import load_robot
from hiwalk.train.config import ConfigError, TrainConfig, preset
from hiwalk.train.env import HiWalkEnv

ROBOT = load_robot()
POLICY_QPOS = 7 + torch.as_tensor(ROBOT.policy_to_model)   # hinge joints follow the free joint in model order
DEFAULT = torch.tensor(ROBOT.array("default_position", ROBOT.policy_joints), dtype=torch.float32)


def slot(name: str) -> slice:
    start = 0
    for term, dim in ACTOR_TERMS:
        if term == name:
            return slice(start, start + dim)
        start += dim
    raise KeyError(name)


def config(num_envs: int, *, layout: str = "lean", randomize: bool = False, **env: object) -> TrainConfig:
    cfg = preset("default")
    cfg.env.num_envs, cfg.env.num_threads = num_envs, 1
    for key, value in env.items():
        setattr(cfg.env, key, value)
    cfg.randomization.enabled = randomize
    cfg.observation = ObservationSpec(layout=layout)
    return cfg


@pytest.mark.parametrize(("layout", "actor", "critic"), [("paper", 795, 276), ("lean", 53, 92)])
def test_observation_sizes(layout: str, actor: int, critic: int) -> None:
    env = HiWalkEnv(config(2, layout=layout), ROBOT)
    assert isinstance(env, VecEnv)
    assert (env.num_envs, env.num_actions, env.max_episode_length) == (2, 14, 1000)
    for obs in (env.get_observations(), env.step(torch.zeros(2, 14))[0]):
        assert tuple(obs["policy"].shape) == (2, actor) and tuple(obs["critic"].shape) == (2, critic)
        assert obs["policy"].dtype == torch.float32


def test_actor_frame_reads_joints_imu_command_and_clock() -> None:
    env = HiWalkEnv(config(3), ROBOT)
    env.commands.standing[:] = False  # the clock runs
    actions = torch.linspace(-1, 1, 14).repeat(3, 1)
    for _ in range(5):
        obs, *_ = env.step(actions)
    frame, scales = obs["policy"], env.cfg.observation.scales
    qpos, qvel = env.backend.read("qpos"), env.backend.read("qvel")
    torch.testing.assert_close(frame[:, slot("joint_pos")], qpos[:, POLICY_QPOS] - DEFAULT)
    torch.testing.assert_close(frame[:, slot("joint_vel")], qvel[:, POLICY_QPOS - 1] * scales["joint_vel"])
    torch.testing.assert_close(frame[:, slot("last_action")], actions)
    torch.testing.assert_close(frame[:, slot("command")], env.commands.command * torch.tensor(scales["command"]))
    angle = 2 * math.pi * 5 * env.policy_dt / env.cfg.gait.cycle_time
    torch.testing.assert_close(frame[:, slot("phase_sin")], torch.full((3, 1), math.sin(angle)))
    # the IMU sits on the torso: the pelvis's orientation and rate, plus the (small) waist yaw
    waist = ROBOT.joint_names.index("waist_yaw")
    torso_rate = qvel[:, 3:6].clone()
    torso_rate[:, 2] += qvel[:, 6 + waist]
    torch.testing.assert_close(frame[:, slot("base_ang_vel")], torso_rate * scales["base_ang_vel"], atol=2e-3,
                               rtol=0)
    torso_rpy = quat_to_rpy(torch, qpos[:, 3:7])
    torso_rpy[:, 2] += qpos[:, 7 + waist]
    torch.testing.assert_close(frame[:, slot("base_rpy")], torso_rpy, atol=2e-3, rtol=0)


def phase_seen(obs: dict) -> torch.Tensor:
    frame = obs["policy"]
    return torch.atan2(frame[:, slot("phase_sin")], frame[:, slot("phase_cos")])[:, 0] / (2 * math.pi) % 1.0


@pytest.mark.parametrize("standing_clock", ["holds", "runs"])
def test_the_gait_clock_holds_at_the_end_of_the_step_under_a_standing_command(standing_clock: str) -> None:
    cfg = config(2)
    cfg.gait.standing_clock = standing_clock
    env = HiWalkEnv(cfg, ROBOT)
    step = env.policy_dt / cfg.gait.cycle_time
    env.commands.standing[:] = torch.tensor([False, True])
    for _ in range(4):
        obs, *_ = env.step(torch.zeros(2, 14))
    held = 0.0 if standing_clock == "holds" else 4 * step
    torch.testing.assert_close(phase_seen(obs), torch.tensor([4 * step, held]), atol=1e-5, rtol=0)
    env.commands.standing[:] = torch.tensor([True, False])  # robot 0 stops mid-step, robot 1 starts walking
    steps_to_end = round((0.5 - 4 * step) / step)
    for _ in range(steps_to_end + 3):
        obs, *_ = env.step(torch.zeros(2, 14))
    walked = (4 + steps_to_end + 3) * step % 1.0
    expected = [0.5, (steps_to_end + 3) * step] if standing_clock == "holds" else [walked, walked]
    torch.testing.assert_close(phase_seen(obs), torch.tensor(expected), atol=1e-4, rtol=0)


def test_actions_are_clipped_targets_around_the_default_pose() -> None:
    runs = []
    for scale in (10.0, 100.0):
        env = HiWalkEnv(config(2), ROBOT)
        arm = ROBOT.policy_joint_names.index("r_shoulder_pitch")
        actions = torch.zeros(2, 14)
        actions[:, arm] = scale   # clipped at action_clip = 10: target = default + 0.25 * 10
        actions[1, arm] = 1.0
        for _ in range(25):
            obs, *_ = env.step(actions)
        runs.append(obs["critic"])
        reached = env.backend.read("qpos")[:, POLICY_QPOS[arm]]
        assert float(reached[1]) == pytest.approx(float(DEFAULT[arm]) + 0.25, abs=0.1)
        assert reached[0] > 1.5
    torch.testing.assert_close(runs[0], runs[1])
    waist = ROBOT.joint_names.index("waist_yaw")
    assert abs(float(env.backend.read("qpos")[0, 7 + waist])) < 0.05   # held joints stay at their default


def test_stands_on_zero_actions() -> None:
    env = HiWalkEnv(config(2), ROBOT)
    start = env.backend.read("qpos")[:, 2].clone()
    for _ in range(100):
        _, _, dones, _ = env.step(torch.zeros(2, 14))
        assert not dones.any()
    assert torch.all((env.backend.read("qpos")[:, 2] - start).abs() < 0.02)


def test_randomised_steps_stay_finite() -> None:
    env = HiWalkEnv(config(6, layout="paper", randomize=True), ROBOT, seed=3)
    generator = torch.Generator().manual_seed(0)
    for _ in range(60):
        obs, rewards, dones, extras = env.step(torch.randn(6, 14, generator=generator))
        check_nan(obs, rewards, dones)
        assert torch.isfinite(rewards).all() and rewards.shape == (6,)
        assert torch.isfinite(obs["policy"]).all() and torch.isfinite(obs["critic"]).all()
        assert extras["time_outs"].dtype == torch.bool


def test_a_fallen_env_is_reset_alone() -> None:
    env = HiWalkEnv(config(3), ROBOT)
    for _ in range(3):
        env.step(torch.zeros(3, 14))
    lying = torch.as_tensor(env.backend.model.key("default").qpos, dtype=torch.float64)[None].clone()
    lying[0, 2] = 0.12
    env.backend.reset(torch.tensor([0]), lying, torch.zeros(1, env.backend.model.nv, dtype=torch.float64),
                      torch.zeros(1, env.backend.model.nu))
    _, _, dones, extras = env.step(torch.zeros(3, 14))
    assert dones.tolist() == [1, 0, 0] and dones.dtype == torch.long
    assert not extras["time_outs"].any()
    assert env.episode_length_buf.tolist() == [0, 4, 4]
    assert float(env.backend.read("qpos")[0, 2]) > 0.4    # standing again
    assert extras["log"]["/env/fall_fraction"] == 1.0
    assert {f"/rewards/{term}" for term in env.rewards.term_names} <= set(extras["log"])


def test_time_outs_end_every_episode_and_are_reported() -> None:
    env = HiWalkEnv(config(2, episode_length_s=0.1), ROBOT)
    assert env.max_episode_length == 5
    for step in range(1, 6):
        _, _, dones, extras = env.step(torch.zeros(2, 14))
        assert bool(dones.all()) == (step == 5)
        assert torch.equal(extras["time_outs"], dones.bool())
    assert env.episode_length_buf.tolist() == [0, 0]


def test_random_episode_starts_move_the_gait_clock() -> None:
    env = HiWalkEnv(config(2), ROBOT)
    env.episode_length_buf = torch.tensor([10, 17])   # as rsl-rl's init_at_random_ep_len does
    env.commands.standing[:] = False
    obs, *_ = env.step(torch.zeros(2, 14))
    phase = torch.tensor([11, 18]) * env.policy_dt / env.cfg.gait.cycle_time
    torch.testing.assert_close(obs["policy"][:, 0], torch.sin(2 * math.pi * phase))


def test_bad_settings_are_refused_with_the_field() -> None:
    cfg = config(2)
    cfg.gait.arms = ("l_shoulder_pitch", "l_elbow")
    with pytest.raises(ConfigError, match=r"^gait\.arms: 'l_elbow' is not a policy joint of robot hi"):
        HiWalkEnv(cfg, ROBOT)
    with pytest.raises(ConfigError, match=r"^env\.physics_timestep: "):
        HiWalkEnv(config(2, physics_timestep=0.003), ROBOT)


def test_the_compiled_env_training_uses_steps_as_the_eager_one() -> None:
    """hiwalk-train compiles the env's tensor code (torch.compile); rewards and observations must not change."""
    cfg = config(4, randomize=True)
    eager, compiled = HiWalkEnv(cfg, ROBOT, seed=5), HiWalkEnv(cfg, ROBOT, seed=5, compiled=True)
    actions = 3.0 * torch.randn(60, 4, 14, generator=torch.Generator().manual_seed(0))  # enough to fall
    resets = 0
    for step_actions in actions:
        (obs_e, rew_e, done_e, _), (obs_c, rew_c, done_c, _) = (env.step(step_actions) for env in (eager, compiled))
        torch.testing.assert_close(obs_c["policy"], obs_e["policy"], atol=1e-4, rtol=1e-4)
        torch.testing.assert_close(obs_c["critic"], obs_e["critic"], atol=1e-4, rtol=1e-4)
        torch.testing.assert_close(rew_c, rew_e, atol=1e-5, rtol=1e-4)
        assert torch.equal(done_c, done_e)
        resets += int(done_e.sum())
    assert resets > 0  # the reset path was compared too
