"""The gait clock and reference: Humanoid-Gym's sine joint offsets for the legs plus a counter-swing for the arms.

Over one cycle sin(2 pi phase) is positive in the first half, when the right leg swings and the left stands, and
negative in the second half, when the left leg swings. A swinging leg lifts its foot by offsets of hip, knee and
ankle pitch proportional to |sin|; near the sign change both feet stand (double support) and the legs hold the
default pose. Each arm's shoulder pitch follows the opposite leg's hip with a full sine, so arms and legs counter-
swing as in human walking. A standing command holds every joint at the default pose with both feet in stance.
The clock itself is the environment's state (`advance_gait_phase`): it holds still under a standing command.
"""

from __future__ import annotations

import math

import torch

from hiwalk.robot import Robot
from hiwalk.train.config import ConfigError, GaitConfig


class GaitReference:
    def __init__(self, cfg: GaitConfig, robot: Robot, device: torch.device | str) -> None:
        self.cfg = cfg
        policy = robot.policy_joint_names
        for key in ("left_leg", "right_leg", "arms"):
            for name in getattr(cfg, key):
                if name not in policy:
                    raise ConfigError(f"gait.{key}: {name!r} is not a policy joint of robot {robot.name} "
                                      f"(policy joints: {', '.join(policy)})")
        self.leg_index = torch.tensor([[policy.index(n) for n in cfg.left_leg],
                                       [policy.index(n) for n in cfg.right_leg]], device=device)
        self.arm_index = torch.tensor([policy.index(n) for n in cfg.arms], device=device)
        self.swing_offsets = cfg.swing_amplitude * torch.tensor(cfg.swing_gains, device=device)
        # An arm swings forward when the opposite thigh does: same sign as the hip pitch gain.
        self.arm_offset = cfg.arm_amplitude * math.copysign(1.0, cfg.swing_gains[0])
        self.default = torch.tensor(robot.array("default_position", robot.policy_joints), dtype=torch.float32,
                                    device=device)

    def reference(self, phase: torch.Tensor, standing: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Reference joint positions (N, 14), absolute, and the expected stance (N, 2) of (left, right) foot."""
        wave = torch.sin(2.0 * math.pi * phase)
        double_support = (wave.abs() < self.cfg.double_support) | standing
        # swing signal of each leg: right swings on the positive half-wave, left on the negative
        leg_wave = torch.stack([-wave, wave], dim=-1)
        swing = leg_wave.clamp(min=0.0) * (~double_support)[:, None]
        ref = self.default.expand(phase.shape[0], -1).clone()
        ref.index_add_(1, self.leg_index.reshape(6), (swing[:, :, None] * self.swing_offsets).reshape(-1, 6))
        # the left arm follows the right leg's full wave and the right arm the left leg's
        arm_wave = leg_wave.flip(-1) * (~standing)[:, None]
        ref.index_add_(1, self.arm_index, self.arm_offset * arm_wave)
        stance = (leg_wave <= 0.0) | double_support[:, None]
        return ref, stance
