"""Velocity commands (vx, vy, wz in the base frame), drawn per environment and redrawn on an interval."""

from __future__ import annotations

import torch

from hiwalk.train.config import CommandConfig


class CommandSampler:
    def __init__(self, cfg: CommandConfig, num_envs: int, device: torch.device | str, policy_dt: float,
                 generator: torch.Generator) -> None:
        self.cfg = cfg
        self._generator = generator
        self._interval_steps = max(1, round(cfg.resample_interval_s / policy_dt))
        ranges = (cfg.lin_vel_x, cfg.lin_vel_y, cfg.ang_vel_z)
        self._low = torch.tensor([r[0] for r in ranges], device=device)
        self._span = torch.tensor([r[1] - r[0] for r in ranges], device=device)
        self._high = torch.tensor([r[1] for r in ranges], device=device)
        self._deadband = torch.tensor(cfg.standing_deadband, device=device)
        # a single-axis draw is uniform over the range less the deadband: [low, -deadband] and [deadband, high]
        self._positive_start = torch.maximum(self._deadband, self._low)
        self._below = (torch.minimum(-self._deadband, self._high) - self._low).clamp(min=0.0)
        self._above = (self._high - self._positive_start).clamp(min=0.0)
        self.command = torch.zeros(num_envs, 3, device=device)
        self.standing = torch.zeros(num_envs, dtype=torch.bool, device=device)
        self._steps_since_draw = torch.zeros(num_envs, dtype=torch.long, device=device)

    def resample(self, env_ids: torch.Tensor) -> None:
        n = env_ids.numel()
        device = self.command.device
        uniform = torch.rand(n, 3, device=device, generator=self._generator)
        draw = self._low + self._span * uniform
        standing = torch.rand(n, device=device, generator=self._generator) < self.cfg.standing_fraction
        # drawn independently, an axis is rarely near zero while another is large: without these the policy
        # meets turning on the spot or stepping straight sideways only at a user's command
        single = torch.rand(n, device=device, generator=self._generator) < self.cfg.single_axis_fraction
        axis = torch.randint(0, 3, (n,), device=device, generator=self._generator)
        only_axis = torch.nn.functional.one_hot(axis, 3).bool()
        draw = torch.where(single[:, None], self._outside_deadband(uniform, draw) * only_axis, draw)
        draw = torch.where(draw.abs() < self._deadband, 0.0, draw)
        draw = self._push_to_edge(draw)
        standing = standing | (draw == 0.0).all(dim=1)
        self.command[env_ids] = draw * (~standing)[:, None]
        self.standing[env_ids] = standing
        self._steps_since_draw[env_ids] = 0

    def _push_to_edge(self, draw: torch.Tensor) -> torch.Tensor:
        """`draw` with, in a share `edge_fraction` of its rows, one moving axis (drawn at random) set to its range's
        edge on its own side. Uniform draws seldom come near an edge, and fewer still combine one axis's edge with
        another axis moving (the top speed while turning), which is where a user's command ends up."""
        n = draw.shape[0]
        device = draw.device
        pushed = torch.rand(n, device=device, generator=self._generator) < self.cfg.edge_fraction
        moving = draw != 0.0
        keys = torch.rand(n, 3, device=device, generator=self._generator) * moving
        chosen = torch.nn.functional.one_hot(keys.argmax(dim=1), 3).bool() & moving & pushed[:, None]
        edge = torch.where(draw > 0.0, self._high, self._low)
        return torch.where(chosen, edge, draw)

    def _outside_deadband(self, uniform: torch.Tensor, draw: torch.Tensor) -> torch.Tensor:
        """(n, 3) per axis uniform over the range's parts outside the deadband, from the same `uniform` numbers
        as `draw` (equal to it at a zero deadband); `draw` where there are no such parts (a range within the
        deadband, or a single value)."""
        length = self._below + self._above
        along = length * uniform
        outside = torch.where(along < self._below, self._low + along, self._positive_start + along - self._below)
        return torch.where(length > 0.0, outside, draw)

    def step(self) -> None:
        """Advance one policy step; redraw the commands whose interval is over."""
        self._steps_since_draw += 1
        due = (self._steps_since_draw >= self._interval_steps).nonzero().squeeze(-1)
        if due.numel():
            self.resample(due)
