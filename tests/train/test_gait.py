"""The gait reference: legs swing half a cycle apart, each arm counter-swings with the opposite leg."""

from __future__ import annotations

import pytest
import torch

from hiwalk.robot import read_robot
from hiwalk.train.config import ConfigError, GaitConfig
from hiwalk.train.gait import GaitReference

ROBOT = read_robot()
INDEX = {name: i for i, name in enumerate(ROBOT.policy_joint_names)}
PHASES = torch.linspace(0.0, 1.0, 201)[:-1]


def offsets(cfg: GaitConfig | None = None, standing: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
    gait = GaitReference(cfg or GaitConfig(), ROBOT, "cpu")
    ref, stance = gait.reference(PHASES, torch.full(PHASES.shape, standing))
    return ref - gait.default, stance


def joint(ref: torch.Tensor, name: str) -> torch.Tensor:
    return ref[:, INDEX[name]]


def correlation(a: torch.Tensor, b: torch.Tensor) -> float:
    return float(torch.corrcoef(torch.stack([a, b]))[0, 1])


def test_each_leg_swings_in_its_half_cycle_and_stands_in_the_other() -> None:
    ref, stance = offsets()
    first_half = PHASES < 0.5
    for side, swings_first in (("r", True), ("l", False)):
        hip, knee, ankle = (joint(ref, f"{side}_{j}") for j in ("hip_pitch", "knee", "ankle_pitch"))
        swinging = first_half if swings_first else ~first_half
        assert torch.all(hip[~swinging] == 0) and torch.all(knee[~swinging] == 0)
        # lift: thigh forward (negative pitch), knee flexed twice as much, ankle keeping the sole level
        assert hip[swinging].min() == pytest.approx(-0.15, abs=1e-3)
        torch.testing.assert_close(knee, -2 * hip)
        torch.testing.assert_close(ankle, hip)
        foot = 1 if side == "r" else 0
        assert torch.all(~stance[hip < 0, foot]) and torch.all(stance[~swinging, foot])
    others = [i for n, i in INDEX.items() if "shoulder" not in n and n.split("_", 1)[1] not in
              ("hip_pitch", "knee", "ankle_pitch")]
    assert torch.all(ref[:, others] == 0)


def test_both_feet_stand_around_the_switch() -> None:
    _, stance = offsets(GaitConfig(double_support=0.2))
    wave = torch.sin(2 * torch.pi * PHASES)
    assert torch.all(stance[wave.abs() < 0.2].all(dim=1))
    assert not torch.any(stance[wave.abs() > 0.21].all(dim=1))


def test_arms_swing_with_the_opposite_thigh() -> None:
    ref, _ = offsets()
    left_arm, right_arm = joint(ref, "l_shoulder_pitch"), joint(ref, "r_shoulder_pitch")
    left_hip, right_hip = joint(ref, "l_hip_pitch"), joint(ref, "r_hip_pitch")
    assert correlation(left_arm, right_hip) > 0.5 and correlation(right_arm, left_hip) > 0.5
    assert correlation(left_arm, left_hip) < -0.5 and correlation(right_arm, right_hip) < -0.5
    torch.testing.assert_close(left_arm, -right_arm)
    assert left_arm.abs().max() == pytest.approx(0.25, abs=1e-3)


def test_standing_holds_the_default_pose_on_both_feet() -> None:
    ref, stance = offsets(standing=True)
    assert torch.all(ref == 0) and torch.all(stance)


def test_gait_joints_must_be_policy_joints() -> None:
    with pytest.raises(ConfigError, match=r"^gait\.left_leg: 'waist_yaw' is not a policy joint"):
        GaitReference(GaitConfig(left_leg=("l_hip_pitch", "l_knee", "waist_yaw")), ROBOT, "cpu")
