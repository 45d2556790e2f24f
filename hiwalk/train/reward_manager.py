"""RewardManager: computes the reward table's active terms for all envs at once, weighs and sums them per env
and episode, and adds what terms need beyond the env's state (gait history, Eq. 2's noise, joint groups)."""

from __future__ import annotations

from collections.abc import Sequence

import torch

from hiwalk.train.fused import fused
from hiwalk.train.gait_history import GaitHistory
from hiwalk.train.reward_table import term_function
from hiwalk.train.reward_terms import ManagerSignals, RewardState
from hiwalk.train.rewards_config import RewardsConfig, RewardsConfigError


class RewardManager:
    """Weighs the active terms, sums them per env and episode and samples Eq. 2's xi, for all envs at once."""

    def __init__(self, cfg: RewardsConfig, num_envs: int, device: torch.device | str, policy_dt: float,
                 cycle_time: float, generator: torch.Generator, *, policy_joint_names: Sequence[str],
                 compiled: bool = False) -> None:
        """`compiled`: fuse the terms' many small tensor operations into a few loops with torch.compile (a
        C++ compiler at the first `compute`); the same rewards up to float rounding, in a fraction of the time."""
        cfg.validate()
        weights = cfg.active_weights()
        if not weights:
            raise RewardsConfigError("rewards.weights: every term weight is 0 (expected a non-zero one)")
        self.cfg = cfg
        self.num_envs = num_envs
        self.device = torch.device(device)
        self.term_names: list[str] = list(weights)
        self._terms = [term_function(name, cfg.coordination_form) for name in self.term_names]
        self._weights = torch.tensor(list(weights.values()), dtype=torch.float32, device=self.device)
        self._episode_sums = torch.zeros(num_envs, len(self.term_names), device=self.device)
        self._history = GaitHistory(num_envs, self.device, policy_dt, cycle_time)
        self._generator = generator
        self._samples_xi = "arm_swing_speed" in weights and cfg.perturbation_gamma != 0.0
        self._no_xi = torch.zeros(num_envs, device=self.device)
        self._splay_joints = torch.tensor(_resolve_joint_groups(cfg.splay_joints, policy_joint_names),
                                          dtype=torch.long, device=self.device)
        self._weigh = fused(self._weigh_terms, compiled)

    def _weigh_terms(self, state: RewardState, signals: ManagerSignals) -> torch.Tensor:
        """(N, terms): weight * term * dt."""
        values = torch.stack([term(state, signals, self.cfg) for term in self._terms], dim=1)
        return values * (self._weights * state.dt)

    def compute(self, state: RewardState) -> torch.Tensor:
        """The step's reward (N,): sum of weight * term * dt, clipped at 0 if only_positive_rewards."""
        history = self._history.push(state)
        xi = self._no_xi
        if self._samples_xi:
            noise = torch.randn(self.num_envs, generator=self._generator, device=self.device)
            xi = noise * self.cfg.perturbation_sigma
        signals = ManagerSignals(**history._asdict(), xi=xi, splay_joints=self._splay_joints)
        weighted = self._weigh(state, signals)
        self._episode_sums += weighted
        total = weighted.sum(dim=1)
        return total.clamp(min=0.0) if self.cfg.only_positive_rewards else total

    def running_sums(self) -> dict[str, torch.Tensor]:
        """Each active term's weighted sum (N,) over every robot's episode so far (a copy)."""
        return {name: self._episode_sums[:, i].clone() for i, name in enumerate(self.term_names)}

    def reset(self, env_ids: torch.Tensor | Sequence[int]) -> dict[str, float]:
        """Mean episode sum of each term over `env_ids` (ids or a bool mask), for
        extras["log"]["/rewards/<term>"]; then zeroes those sums and the envs' gait history. {} for no env."""
        ids = torch.as_tensor(env_ids, device=self.device)
        if ids.dtype == torch.bool:
            ids = ids.nonzero().squeeze(-1)
        if ids.numel() == 0:
            return {}
        means = self._episode_sums[ids].mean(dim=0).tolist()
        self._episode_sums[ids] = 0.0
        self._history.reset(ids)
        return dict(zip(self.term_names, means, strict=True))


def _resolve_joint_groups(groups: Sequence[Sequence[str]], joint_names: Sequence[str]) -> list[list[int]]:
    names = list(joint_names)
    for group in groups:
        for name in group:
            if name not in names:
                raise RewardsConfigError(f"rewards.splay_joints: unknown joint {name!r} "
                                         f"(policy joints: {', '.join(names)})")
    return [[names.index(name) for name in group] for group in groups]
