"""A zero-cost rsl-rl VecEnv: observations of the training shapes, zero rewards, no physics.

It isolates the learner's own cost (rollout inference, storage, PPO update) for benchmarks, and lets the
learner be built and exported without MuJoCo, e.g. to rebuild the networks of a saved run.
Episodes still end on a timer so recurrent mini-batches see real trajectory splits and padding.
"""

from __future__ import annotations

import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from hiwalk.robot import Robot
from hiwalk.train.config import TrainConfig, control_timing


class NullVecEnv(VecEnv):
    def __init__(
        self,
        num_envs: int,
        actor_dim: int,
        critic_dim: int,
        num_actions: int,
        max_episode_length: int = 1000,
        device: str = "cpu",
        seed: int = 0,
    ) -> None:
        self.num_envs = num_envs
        self.num_actions = num_actions
        self.max_episode_length = max_episode_length
        self.device = device
        self.cfg = {"env": "null", "actor_dim": actor_dim, "critic_dim": critic_dim}
        generator = torch.Generator(device=device).manual_seed(seed)
        # Fixed random observations: the networks see realistic magnitudes, the environment costs nothing.
        self._obs = TensorDict(
            {"policy": torch.randn(num_envs, actor_dim, generator=generator, device=device),
             "critic": torch.randn(num_envs, critic_dim, generator=generator, device=device)},
            batch_size=[num_envs], device=device)
        self._rewards = torch.zeros(num_envs, device=device)
        self.episode_length_buf = torch.zeros(num_envs, dtype=torch.long, device=device)

    def get_observations(self) -> TensorDict:
        return self._obs

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        self.episode_length_buf += 1
        time_outs = self.episode_length_buf >= self.max_episode_length
        self.episode_length_buf[time_outs] = 0
        return self._obs, self._rewards, time_outs.long(), {"time_outs": time_outs, "log": {}}


def null_env_for(cfg: TrainConfig, robot: Robot, seed: int = 0, num_envs: int | None = None) -> NullVecEnv:
    """The stand-in for `HiWalkEnv(cfg, robot)`: its env count, observation sizes and episode length."""
    rate = control_timing(cfg.env, robot).policy_rate_hz
    return NullVecEnv(num_envs or cfg.env.num_envs, cfg.observation.actor_dim, cfg.observation.critic_dim,
                      len(robot.policy_joints), max_episode_length=round(cfg.env.episode_length_s * rate),
                      device=cfg.runner.device, seed=seed)
