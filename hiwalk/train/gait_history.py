"""The reward manager's memory of the last gait cycle: each env's arm, thigh and hand signals half a cycle ago,
its hands' RMS speed, its base's mean velocity and each foot's stance share, over ring buffers."""

from __future__ import annotations

import math
from typing import NamedTuple

import torch

from hiwalk.train.reward_terms import RewardState


class CycleSignals(NamedTuple):
    """GaitHistory's view of the step it was just given: ManagerSignals' history fields."""

    arm_pos_half_cycle_ago: torch.Tensor
    thigh_pos_half_cycle_ago: torch.Tensor
    hand_vel_half_cycle_ago: torch.Tensor
    history_ready: torch.Tensor
    hand_speed_rms: torch.Tensor
    cycle_mean_velocity: torch.Tensor
    cycle_stance_share: torch.Tensor
    cycle_ready: torch.Tensor


class GaitHistory:
    """Ring buffers of the arm, thigh and hand signals, shared by all envs (one write index).

    Half a cycle is rarely a whole number of policy steps (0.25 s / 0.02 s = 12.5), so the delayed value is
    interpolated between the two neighbouring samples. The last gait cycle's squared hand speeds, base velocities
    and foot contacts share one window, zeroed on reset, so its plain sums are over the episode's own samples.
    """

    def __init__(self, num_envs: int, device: torch.device | str, policy_dt: float,
                 cycle_time: float) -> None:
        delay = 0.5 * cycle_time / policy_dt
        self._near = math.floor(delay + 1e-9)
        self._fraction = delay - self._near if delay - self._near > 1e-9 else 0.0
        self._far = self._near + 1 if self._fraction else self._near
        self._window = max(1, round(cycle_time / policy_dt))
        # Channels: arm_pos (2), thigh_pos (2), hand_vel (2 x 3).
        self._samples = torch.zeros(num_envs, self._far + 1, 10, device=device)
        # Channels: squared hand speeds (2), base vx, vy, wz (3), foot contacts (2); averaged over the window.
        self._cycle = torch.zeros(num_envs, self._window, 7, device=device)
        self._count = torch.zeros(num_envs, dtype=torch.long, device=device)
        self._step = -1

    def push(self, s: RewardState) -> CycleSignals:
        """Record this step and return what the history says about it."""
        self._step += 1
        num_envs = s.arm_pos.shape[0]
        length = self._far + 1
        self._samples[:, self._step % length] = torch.cat(
            (s.arm_pos, s.thigh_pos, s.hand_vel.reshape(num_envs, 6)), dim=1)
        self._cycle[:, self._step % self._window] = torch.cat(
            (torch.square(s.hand_vel).sum(dim=-1), s.base_lin_vel[:, :2], s.base_ang_vel[:, 2:],
             s.foot_contact.float()), dim=1)
        self._count += 1
        near = self._samples[:, (self._step - self._near) % length]
        far = self._samples[:, (self._step - self._far) % length]
        delayed = near + self._fraction * (far - near)
        ready = self._count > self._far
        samples_in_window = self._count.clamp(max=self._window)[:, None]
        cycle_mean = self._cycle.sum(dim=1) / samples_in_window
        return CycleSignals(delayed[:, 0:2], delayed[:, 2:4], delayed[:, 4:10].reshape(num_envs, 2, 3), ready,
                            torch.sqrt(cycle_mean[:, 0:2]), cycle_mean[:, 2:5], cycle_mean[:, 5:7],
                            self._count >= self._window)

    def reset(self, env_ids: torch.Tensor) -> None:
        self._count[env_ids] = 0
        self._cycle[env_ids] = 0.0
