"""Every reward term's value, and the manager's step rewards, on a fixed random state are what they were when
reward_values.json was written (by main's code before the term table was restructured: policy v2 trains on
these rewards, so a refactor must not move them). Rewrite the file only for an intended change of a reward:

    PYTHONPATH=. python tests/train/test_reward_values.py
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import torch

from hiwalk.robot import read_robot
from hiwalk.train import rewards as R
from hiwalk.train.reward_table import TERM_NAMES
from hiwalk.train.rewards_config import RewardsConfig

GOLDEN = Path(__file__).parent / "data" / "reward_values.json"
N = 16
FLAGS = ("foot_contact", "first_contact", "stance_mask", "standing")
SHAPES = {"command": (N, 3), "base_lin_vel": (N, 3), "base_ang_vel": (N, 3), "projected_gravity": (N, 3),
          "base_height": (N,), "base_lin_acc": (N, 3), "base_quat": (N, 4), "joint_pos": (N, 14),
          "joint_vel": (N, 14), "joint_acc": (N, 14), "default_joint_pos": (14,), "ref_joint_pos": (N, 14),
          "joint_torque": (N, 14), "position_limits": (14, 2), "velocity_limits": (14,), "effort_limits": (14,),
          "actions": (N, 14), "last_actions": (N, 14), "last_last_actions": (N, 14), "foot_pos": (N, 2, 3),
          "foot_vel": (N, 2, 3), "foot_contact": (N, 2), "foot_contact_force": (N, 2), "feet_air_time": (N, 2),
          "first_contact": (N, 2), "knee_pos": (N, 2, 3), "stance_mask": (N, 2), "gait_phase": (N,),
          "body_contact": (N,), "hand_vel": (N, 2, 3), "arm_pos": (N, 2), "arm_vel": (N, 2),
          "thigh_pos": (N, 2), "thigh_vel": (N, 2), "arm_default_pos": (2,), "thigh_default_pos": (2,),
          "standing": (N,)}
# Spreads that put the terms in their interesting ranges (e.g. contact forces about the 190 N cap).
SPREAD = {"foot_contact_force": 200.0, "joint_torque": 30.0, "joint_acc": 50.0, "base_lin_acc": 5.0,
          "feet_air_time": 0.5, "velocity_limits": 10.0, "effort_limits": 30.0}


def random_state(seed: int) -> tuple[R.RewardState, R.ManagerSignals]:
    generator = torch.Generator().manual_seed(seed)
    values = {}
    for f in dataclasses.fields(R.RewardState):
        if f.name == "dt":
            continue
        sample = torch.randn(SHAPES[f.name], generator=generator)
        if f.name in FLAGS:
            values[f.name] = sample > 0.0
        elif f.name == "body_contact":
            values[f.name] = (sample.abs() * 2).long()
        elif f.name == "position_limits":
            values[f.name] = torch.sort(sample, dim=1).values
        elif f.name == "base_height":
            values[f.name] = 0.46 + 0.1 * sample
        elif f.name in ("foot_pos", "knee_pos"):
            values[f.name] = 0.2 * sample
        else:
            values[f.name] = sample * SPREAD.get(f.name, 0.5)
    values["foot_pos"][..., 2] = 0.04 + 0.01 * values["foot_pos"][..., 2]  # about feet_clearance's band
    values["base_quat"] = torch.nn.functional.normalize(values["base_quat"], dim=1)
    values["projected_gravity"] = torch.nn.functional.normalize(values["projected_gravity"], dim=1)
    state = R.RewardState(dt=0.02, **values)
    signals = R.ManagerSignals(
        arm_pos_half_cycle_ago=torch.randn(N, 2, generator=generator) * 0.5,
        thigh_pos_half_cycle_ago=torch.randn(N, 2, generator=generator) * 0.5,
        hand_vel_half_cycle_ago=torch.randn(N, 2, 3, generator=generator) * 0.5,
        history_ready=torch.randn(N, generator=generator) > -0.5,
        hand_speed_rms=torch.randn(N, 2, generator=generator).abs(),
        xi=torch.randn(N, generator=generator), splay_joints=torch.tensor([[1, 2], [7, 8]]),
        cycle_mean_velocity=torch.randn(N, 3, generator=generator) * 0.5,
        cycle_stance_share=torch.rand(N, 2, generator=generator),
        cycle_ready=torch.randn(N, generator=generator) > -0.5)
    return state, signals


def reward_values() -> dict[str, list[float]]:
    """Each term in each form on one random state; three steps of the default manager (each form, the arm
    ablation; unclipped, and clipped at 0) on three more, with the episode sums of its weighted terms."""
    # the weights and kernel the golden file was written with: it pins the terms and the manager, not the tuning
    golden_weights = {"tracking_lin_vel": 1.2, "tracking_ang_vel": 1.1, "track_vel_hard": 0.5}
    cfg = RewardsConfig(weights={**RewardsConfig().weights, **golden_weights}, tracking_sharpness=5.0)
    state, signals = random_state(0)
    values = {f"{name}/{form}": R.term_function(name, form)(state, signals, cfg).tolist()
              for name in TERM_NAMES for form in ("intent", "literal")}
    names = read_robot().policy_joint_names
    unclipped = {"only_positive_rewards": False}
    for label, changes in (("intent", unclipped), ("literal", {**unclipped, "coordination_form": "literal"}),
                           ("ablation", {**unclipped, "arm_and_coordination": False}), ("clipped", {})):
        manager = R.RewardManager(dataclasses.replace(cfg, **changes), N, "cpu", 0.02, 0.5,
                                  torch.Generator().manual_seed(1), policy_joint_names=names)
        steps = [manager.compute(random_state(seed)[0]).tolist() for seed in (1, 2, 3)]
        values[f"manager/{label}"] = [v for step in steps for v in step]
        values[f"manager/{label}/episode_sums"] = list(manager.reset(torch.arange(N)).values())
    return values


def test_every_term_and_the_manager_give_the_values_main_gave() -> None:
    golden = json.loads(GOLDEN.read_text())
    now = reward_values()
    assert now.keys() == golden.keys()
    for key, expected in golden.items():
        # exact on the machine that wrote the file; other CPUs may round exp() differently in the last bit
        torch.testing.assert_close(torch.tensor(now[key]), torch.tensor(expected), rtol=1e-6, atol=1e-9,
                                   msg=lambda m, key=key: f"{key}: {m}")


if __name__ == "__main__":
    GOLDEN.write_text(json.dumps(reward_values(), indent=0) + "\n")
    print(f"{GOLDEN}: {len(json.loads(GOLDEN.read_text()))} series")
