"""Reward terms against hand-computed values on crafted states; the manager's history, noise and sums."""

from __future__ import annotations

import inspect
import math
from dataclasses import replace
from pathlib import Path

import pytest
import torch

from hiwalk.robot import read_robot
from hiwalk.train import rewards as R
from hiwalk.train.reward_table import REWARD_TABLE, TERM_NAMES
from hiwalk.train.rewards_config import RewardsConfig, RewardsConfigError

ROBOT = read_robot()
ARM_AND_COORDINATION_WEIGHTS = {term.name: term.weight for term in REWARD_TABLE if term.paper}
LOCOMOTION_WEIGHTS = {term.name: term.weight for term in REWARD_TABLE if not term.paper}
NAMES = ROBOT.policy_joint_names
DT = 0.02
CYCLE = 0.5
# The parameters the hand-computed values below assume, spelled out so that retuning a default breaks nothing.
CFG = RewardsConfig(
    tracking_sharpness=5.0, base_height_target=0.46, base_acc_sharpness=0.03, feet_clearance_target=0.04,
    feet_clearance_tolerance=0.01, feet_air_time_max=0.4, feet_max_contact_force=190.0,
    feet_min_distance=0.15, feet_max_distance=0.28, knee_min_distance=0.15, knee_max_distance=0.26,
    soft_position_limit=0.95, soft_velocity_limit=0.9, soft_torque_limit=0.9, arm_speed_min=0.4,
    arm_speed_max=1.45, arm_speed_opt=0.8, arm_speed_penalty=1.0, arm_speed_rise=10.0, arm_speed_fall=10.0,
    perturbation_gamma=0.05, angle_ratio_left_arm=1.5, angle_ratio_right_arm=1.5, velocity_ratio_left_arm=1.0,
    velocity_ratio_right_arm=1.0, counter_swing_softening=0.1, velocity_agreement_softening=1.0,
    cycle_tracking_lin_scale=0.1, cycle_tracking_ang_scale=0.2)


def state(n: int = 2, **fields: object) -> R.RewardState:
    """A walking robot at its default pose, upright, at rest; `fields` replace entries (lists: tensors)."""
    z = torch.zeros
    default = policy_array("default_position")
    base = dict(
        dt=DT, command=z(n, 3), base_lin_vel=z(n, 3), base_ang_vel=z(n, 3),
        projected_gravity=torch.tensor([[0.0, 0.0, -1.0]]).repeat(n, 1), base_height=torch.full((n,), 0.46),
        base_lin_acc=z(n, 3), base_quat=torch.tensor([[1.0, 0.0, 0.0, 0.0]]).repeat(n, 1),
        joint_pos=default.repeat(n, 1), joint_vel=z(n, 14), joint_acc=z(n, 14), default_joint_pos=default,
        ref_joint_pos=default.repeat(n, 1), joint_torque=z(n, 14),
        position_limits=policy_array("position_limits"), velocity_limits=policy_array("velocity_limit"),
        effort_limits=policy_array("effort_limit"),
        actions=z(n, 14), last_actions=z(n, 14), last_last_actions=z(n, 14),
        foot_pos=torch.tensor([[[0.0, 0.1, 0.0], [0.0, -0.1, 0.0]]]).repeat(n, 1, 1), foot_vel=z(n, 2, 3),
        foot_contact=torch.ones(n, 2, dtype=torch.bool), foot_contact_force=torch.full((n, 2), 75.0),
        feet_air_time=z(n, 2), first_contact=torch.zeros(n, 2, dtype=torch.bool),
        knee_pos=torch.tensor([[[0.0, 0.1, 0.22], [0.0, -0.1, 0.22]]]).repeat(n, 1, 1),
        stance_mask=torch.ones(n, 2, dtype=torch.bool), gait_phase=z(n),
        body_contact=torch.zeros(n, dtype=torch.long),
        hand_vel=z(n, 2, 3), arm_pos=z(n, 2), arm_vel=z(n, 2), thigh_pos=torch.full((n, 2), -0.25),
        thigh_vel=z(n, 2), arm_default_pos=z(2), thigh_default_pos=torch.full((2,), -0.25),
        standing=torch.zeros(n, dtype=torch.bool),
    )
    for key, value in fields.items():
        base[key] = value if isinstance(value, (torch.Tensor, float)) else torch.tensor(value)
    base["foot_contact"], base["stance_mask"], base["first_contact"], base["standing"] = (
        base[k].bool() for k in ("foot_contact", "stance_mask", "first_contact", "standing"))
    return R.RewardState(**base)


def policy_array(field: str) -> torch.Tensor:
    return torch.tensor(ROBOT.array(field, ROBOT.policy_joints), dtype=torch.float32)


def signals(n: int = 2, **fields: object) -> R.ManagerSignals:
    z = torch.zeros
    base = dict(arm_pos_half_cycle_ago=z(n, 2), thigh_pos_half_cycle_ago=torch.full((n, 2), -0.25),
                hand_vel_half_cycle_ago=z(n, 2, 3), history_ready=torch.ones(n, dtype=torch.bool),
                hand_speed_rms=z(n, 2), cycle_mean_velocity=z(n, 3), cycle_stance_share=z(n, 2),
                cycle_ready=torch.ones(n, dtype=torch.bool), xi=z(n),
                splay_joints=torch.tensor([[1, 2], [7, 8]]))
    base.update({k: v if isinstance(v, torch.Tensor) else torch.tensor(v) for k, v in fields.items()})
    return R.ManagerSignals(**base)


def close(actual: torch.Tensor, expected: list[float]) -> None:
    torch.testing.assert_close(actual, torch.tensor(expected, dtype=actual.dtype), atol=1e-5, rtol=1e-5)


def joints(n: int, values: dict[str, float], base: torch.Tensor | None = None) -> torch.Tensor:
    out = torch.zeros(n, 14) if base is None else base.repeat(n, 1)
    for name, value in values.items():
        out[:, NAMES.index(name)] += value
    return out


# ---------------------------------------------------------------- locomotion terms

def test_velocity_tracking_terms():
    s = state(command=[[0.4, 0.0, 0.5], [0.4, 0.0, 0.0]],
              base_lin_vel=[[0.3, 0.1, 0.1], [0.1, 0.4, 0.0]],
              base_ang_vel=[[0.3, 0.4, 0.3], [0.0, 0.0, 0.0]])
    g = signals()
    close(R.tracking_lin_vel(s, g, CFG), [math.exp(-0.02 * 5), math.exp(-0.25 * 5)])
    close(R.tracking_ang_vel(s, g, CFG), [math.exp(-0.04 * 5), 1.0])
    close(R.vel_mismatch(s, g, CFG), [(math.exp(-0.1) + math.exp(-2.5)) / 2, 1.0])
    # env 1: |e_xy| = 0.5, e_wz = 0
    close(R.track_vel_hard(s, g, CFG)[1:], [(math.exp(-5) + 1) / 2 - 0.1])


def test_cycle_mean_tracking_scores_the_mean_velocity_not_the_instant():
    # env 0 swings hard within the step but its cycle mean is the command; env 1 side-steps at half the command
    s = state(command=[[0.4, 0.0, 0.5], [0.0, 0.3, 0.0]],
              base_lin_vel=[[0.9, -0.4, 0.0], [0.0, 0.15, 0.0]], base_ang_vel=[[0.0, 0.0, 1.5], [0.0, 0.0, 0.1]])
    g = signals(cycle_mean_velocity=[[0.4, 0.0, 0.5], [0.0, 0.15, 0.1]])
    close(R.tracking_cycle_lin_vel(s, g, CFG), [1.0, math.exp(-0.15 / 0.1)])
    close(R.tracking_cycle_ang_vel(s, g, CFG), [1.0, math.exp(-0.1 / 0.2)])
    assert R.tracking_lin_vel(s, g, CFG)[0] < 0.3   # the instantaneous term punishes env 0's swing


def test_low_speed_bands_and_sign():
    s = state(5, command=[[0.4, 0, 0]] * 4 + [[0.05, 0, 0]],
              base_lin_vel=[[0.1, 0, 0], [0.4, 0, 0], [0.6, 0, 0], [-0.3, 0, 0], [0.0, 0, 0]])
    close(R.low_speed(s, signals(5), CFG), [-1.0, 1.2, 0.0, -2.0, 0.0])


def test_orientation_height_and_acceleration():
    s = state(projected_gravity=[[0.0, -math.sin(0.1), -math.cos(0.1)], [math.sin(0.2), 0.0, -math.cos(0.2)]],
              base_height=[0.45, 0.46], base_lin_acc=[[3.0, 4.0, 0.0], [0.0, 0.0, 0.0]])
    g = signals()
    close(R.orientation(s, g, CFG), [(math.exp(-1.0) + math.exp(-20 * math.sin(0.1))) / 2,
                                     (math.exp(-2.0) + math.exp(-20 * math.sin(0.2))) / 2])
    close(R.base_height(s, g, CFG), [math.exp(-1.0), 1.0])
    close(R.base_acc(s, g, CFG), [math.exp(-5 * 0.03), 1.0])


def test_foot_terms():
    s = state(3, foot_pos=[[[0, 0.1, 0.045], [0, -0.1, 0.04]], [[0, 0.1, 0.02], [0, -0.1, 0.041]],
                           [[0, 0.1, 0.04], [0, -0.1, 0.04]]],
              stance_mask=[[0, 1], [0, 0], [1, 1]],
              foot_contact=[[1, 0], [1, 1], [0, 1]],
              feet_air_time=[[0.3, 0.6], [0.3, 0.0], [0.0, 0.0]], first_contact=[[1, 1], [0, 0], [0, 1]],
              foot_vel=[[[0.03, 0.04, 1.0], [5.0, 0, 0]], [[0.0, 0.0, 0.0], [0.0, 0.09, 0.0]],
                        [[0, 0, 0]] * 2],
              foot_contact_force=[[200.0, 100.0], [700.0, 0.0], [0.0, 0.0]])
    g = signals(3)
    close(R.feet_clearance(s, g, CFG), [1.0, 1.0, 0.0])
    # swing feet only, linear up to the 0.04 m target: 0.02 m is half way, 0.041 and 0.045 are there
    close(R.swing_foot_lift(s, g, CFG), [1.0, 0.5 + 1.0, 0.0])
    # contact vs stance: (T,F)/(F,T) -> both wrong; (T,T)/(F,F) -> both wrong; (F,T)/(T,T) -> one right
    close(R.feet_contact_number(s, g, CFG), [-0.3, -0.3, (1 - 0.3) / 2])
    close(R.feet_air_time(s, g, CFG), [0.3 + 0.4, 0.0, 0.0])
    close(R.foot_slip(s, g, CFG), [math.sqrt(0.05), 0.3, 0.0])
    close(R.feet_contact_forces(s, g, CFG), [10.0, 400.0, 0.0])


def test_stand_still_counts_the_feet_off_the_ground_only_under_a_standing_command():
    contact = [[1, 1], [1, 0], [0, 0], [0, 0]]
    standing = state(4, foot_contact=contact, standing=[1, 1, 1, 0])
    close(R.stand_still(standing, signals(4), CFG), [0.0, 1.0, 2.0, 0.0])


def test_standing_arm_speed_sums_the_arm_speeds_only_under_a_standing_command():
    legs_moving = torch.full((3, 14), 2.0)   # not the term's: stand_still has the feet
    s = state(3, arm_vel=[[1.5, -0.5], [1.5, -0.5], [0.0, 0.0]], joint_vel=legs_moving, standing=[1, 0, 1])
    close(R.standing_arm_speed(s, signals(3), CFG), [2.0, 0.0, 0.0])


def test_standing_arm_pose_sums_the_arms_offsets_from_their_defaults_only_under_a_standing_command():
    default = policy_array("default_position")[[NAMES.index("l_shoulder_pitch"), NAMES.index("r_shoulder_pitch")]]
    s = state(3, arm_pos=default + torch.tensor([[0.2, -0.1], [0.2, -0.1], [0.0, 0.0]]),
              arm_default_pos=default, standing=[1, 0, 1])
    close(R.standing_arm_pose(s, signals(3), CFG), [0.3, 0.0, 0.0])


def test_arm_swing_excess_sums_the_arms_swing_past_the_free_half_range_only_while_walking():
    default = policy_array("default_position")[[NAMES.index("l_shoulder_pitch"), NAMES.index("r_shoulder_pitch")]]
    s = state(3, arm_pos=default + torch.tensor([[0.38, -0.30], [0.38, -0.30], [0.2, -0.2]]),
              arm_default_pos=default, standing=[0, 1, 0])
    close(R.arm_swing_excess(s, signals(3), CFG), [0.12, 0.0, 0.0])


def test_stance_share_asymmetry_is_the_feet_s_share_difference_over_a_whole_walking_cycle():
    s = state(4, standing=[0, 0, 1, 0])
    g = signals(4, cycle_stance_share=[[0.6, 0.45], [0.5, 0.5], [0.6, 0.4], [0.9, 0.3]],
                cycle_ready=[True, True, True, False])
    close(R.stance_share_asymmetry(s, g, CFG), [0.15, 0.0, 0.0, 0.0])


def test_a_side_step_command_widens_the_distance_bands_by_its_stride():
    wide = dict(foot_pos=[[[0.0, 0.18, 0], [0.0, -0.18, 0]]] * 3, knee_pos=[[[0.0, 0.17, 0.2], [0.0, -0.17, 0.2]]] * 3)
    s = state(3, command=[[0.0, 0.0, 0.0], [0.0, -0.2, 0.0], [0.0, 0.1, 0.0]], **wide)
    # 0.36 m apart: 0.08 past the feet's 0.28 edge at no side-step, inside 0.28 + 0.5 * 0.2, 0.02 past 0.28 + 0.05
    close(R.feet_distance(s, signals(3), CFG), [(1 + math.exp(-8)) / 2, 1.0, (1 + math.exp(-3)) / 2])
    close(R.knee_distance(s, signals(3), CFG), [(1 + math.exp(-8)) / 2, 1.0, (1 + math.exp(-3)) / 2])


def test_feet_and_knee_distance_are_lateral_in_the_heading_frame():
    facing_left = [math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)]   # yaw 90 deg: heading y is -x
    s = state(3, base_quat=[facing_left, [1.0, 0, 0, 0], [1.0, 0, 0, 0]],
              foot_pos=[[[-0.10, 0.0, 0], [0.0, 0.5, 0]], [[0.3, 0.3, 0], [0.0, 0.0, 0]],
                        [[0.0, -0.05, 0], [0.0, 0.05, 0]]],
              knee_pos=[[[-0.2, 0.0, 0.2], [0.0, 0.0, 0.2]], [[0.0, 0.2, 0.2], [0.0, 0.0, 0.2]],
                        [[0.0, 0.1, 0.2], [0.0, -0.1, 0.2]]])
    g = signals(3)
    # lateral separations: 0.10 (too close by 0.05), 0.30 (too far by 0.02; the 0.3 m stride is ignored),
    # -0.10 (crossed: 0.25 below the minimum)
    close(R.feet_distance(s, g, CFG),
          [(math.exp(-5) + 1) / 2, (1 + math.exp(-2)) / 2, (math.exp(-25) + 1) / 2])
    close(R.knee_distance(s, g, CFG), [1.0, 1.0, 1.0])


def test_joint_position_terms():
    default = state().default_joint_pos
    s = state(joint_pos=torch.cat((joints(1, {"l_knee": 0.3, "r_knee": 0.4}, default),
                                   joints(1, {"l_hip_roll": 0.2}, default))),
              ref_joint_pos=default.repeat(2, 1))
    g = signals(splay_joints=[[NAMES.index("l_hip_roll"), NAMES.index("l_hip_yaw")],
                              [NAMES.index("r_hip_roll"), NAMES.index("r_hip_yaw")]])
    close(R.joint_pos(s, g, CFG), [math.exp(-1.0) - 0.1, math.exp(-0.4) - 0.2 * 0.2])
    close(R.default_joint_pos(s, g, CFG), [1.0 - 0.005, math.exp(-10.0) - 0.002])
    # a commanded turn of 0.4 rad/s allows 0.25 * 0.4 = 0.1 rad more splay: the 0.2 rad hip roll is then free
    turning = replace(s, command=torch.tensor([[0.0, 0.0, 0.4], [0.0, 0.0, -0.4]]))
    close(R.default_joint_pos(turning, g, replace(CFG, splay_turn_allowance=0.25)), [1.0 - 0.005, 1.0 - 0.002])
    # a sideways step of 0.1 m/s allows 1.0 * 0.1 rad more: the hip roll is free then, and only then
    sideways = replace(s, command=torch.tensor([[0.0, 0.1, 0.0], [0.0, -0.1, 0.0]]))
    free, none = replace(CFG, splay_side_allowance=1.0), replace(CFG, splay_side_allowance=0.0)
    close(R.default_joint_pos(sideways, g, free), [1.0 - 0.005, 1.0 - 0.002])
    close(R.default_joint_pos(sideways, g, none), [1.0 - 0.005, math.exp(-10.0) - 0.002])


def test_a_standing_robot_earns_nothing_for_stepping_in_place():
    touchdown = dict(feet_air_time=[[0.3, 0.3], [0.3, 0.3]], first_contact=[[1, 1], [1, 1]])
    close(R.feet_air_time(state(standing=[1, 0], **touchdown), signals(), CFG), [0.0, 0.6])


def test_effort_smoothness_and_collision_terms():
    s = state(actions=joints(2, {"l_knee": 1.0}), last_actions=joints(2, {"l_knee": 0.5, "r_knee": 0.2}),
              last_last_actions=joints(2, {"r_knee": 0.5}),
              joint_torque=joints(2, {"l_knee": 3.0, "r_knee": 4.0}),
              joint_vel=joints(2, {"l_hip_pitch": 2.0}), joint_acc=joints(2, {"r_ankle_roll": 100.0}),
              body_contact=[2, 0])
    g = signals()
    # first: 0.25 + 0.04; second: (1 - 1)^2 + (0 - 0.4 + 0.5)^2; third: 0.05 * 1
    close(R.action_smoothness(s, g, CFG), [0.29 + 0.01 + 0.05] * 2)
    close(R.torques(s, g, CFG), [25.0, 25.0])
    close(R.dof_vel(s, g, CFG), [4.0, 4.0])
    close(R.dof_acc(s, g, CFG), [1e4, 1e4])
    close(R.collision(s, g, CFG), [2.0, 0.0])


def test_limit_terms_use_soft_limits():
    default = state().default_joint_pos
    # ankle roll range +-0.8 shrinks to +-0.76; the knee, default 0.5, goes to -0.1
    s = state(joint_pos=joints(2, {"l_ankle_roll": 0.8, "r_knee": -0.6}, default),
              joint_vel=torch.cat((joints(1, {"l_knee": 18.5}), joints(1, {"l_knee": -25.0}))),
              joint_torque=torch.cat((joints(1, {"l_knee": 23.0}), joints(1, {}))))
    g = signals()
    # knee range [0, 2.23] shrinks to [0.05575, 2.17425]; -0.1 is 0.15575 below it
    close(R.dof_pos_limits(s, g, CFG), [0.04 + 0.15575] * 2)
    close(R.dof_vel_limits(s, g, CFG), [0.5, 1.0])
    close(R.torque_limits(s, g, CFG), [1.4, 0.0])


# ---------------------------------------------------------------- the paper's terms, literal and intent

def test_arm_swing_speed_matches_eq_1_and_2():
    s = state(3, hand_vel=[[[0.8, 0, 0], [0.0, 0, 0]], [[0.0, 1.45, 0.0], [0.0, 0.0, 0.0]],
                           [[0.8, 0, 0], [0.8, 0, 0]]], standing=[0, 0, 1])
    g = signals(3, xi=[0.0, 2.0, 0.0], hand_speed_rms=[[0.4, 0.4], [0.0, 0.0], [0.8, 0.8]])

    def sigmoid(x: float) -> float:
        return 1 / (1 + math.exp(-x))

    at_opt = sigmoid(4.0) * (1 - sigmoid(-6.5))
    still = sigmoid(-4.0) * (1 - sigmoid(-14.5)) * (1 - 0.8)
    at_max = sigmoid(10.5) * 0.5 * (1 - 0.65)
    close(R.arm_swing_speed_literal(s, g, CFG),
          [(at_opt + still) / 2, (at_max + still) / 2 + 0.05 * 2.0, 0.0])
    at_min = 0.5 * (1 - sigmoid(-10.5)) * (1 - 0.4)
    close(R.arm_swing_speed_intent(s, g, CFG), [at_min, still + 0.1, 0.0])


def test_literal_symmetry_and_coordination_terms():
    s = state(hand_vel=[[[1.0, 0, 0.2], [-0.5, 0, 0.2]], [[0.0, 0, 0], [0.0, 0, 0]]],
              arm_pos=[[-0.3, 0.3], [0.2, -0.2]], thigh_pos=[[0.1, -0.2], [0.1, -0.3]],
              arm_vel=[[2.0, -2.0], [0.0, 0.0]], thigh_vel=[[-1.0, 1.0], [0.0, 0.0]])
    g = signals()
    close(R.arm_speed_asymmetry_literal(s, g, CFG), [1.5, 0.0])
    close(R.arm_position_asymmetry_literal(s, g, CFG), [0.6, 0.4])
    close(R.arm_same_direction_literal(s, g, CFG), [math.hypot(0.5, 0.4), 0.0])
    close(R.thigh_asymmetry_literal(s, g, CFG), [0.3, 0.4])
    close(R.arm_counter_swing_literal(s, g, CFG), [0.5 - 0.04, 0.0])
    # |-0.3 - 1.5 (-0.2)| + |0.3 - 1.5 (0.1)|; |0.2 - 1.5 (-0.3)| + |-0.2 - 1.5 (0.1)|
    close(R.arm_thigh_angle_mismatch_literal(s, g, CFG), [0.15, 0.65 + 0.35])
    close(R.arm_thigh_velocity_agreement_literal(s, g, CFG), [2.0 + 2.0, 0.0])


def test_intent_forms_on_a_crafted_state():
    s = state(hand_vel=[[[1.0, 0.1, 0.2], [-0.5, 0.1, 0.2]], [[0.0, 0, 0], [0.0, 0, 0]]],
              arm_pos=[[-0.3, 0.3], [0.2, -0.2]], thigh_pos=[[0.1, -0.2], [-0.25, -0.25]],
              arm_vel=[[2.0, -2.0], [0.0, 0.0]], thigh_vel=[[-1.0, 1.0], [0.0, 0.0]])
    g = signals(hand_vel_half_cycle_ago=[[[-0.5, -0.1, 0.2], [1.0, -0.1, 0.2]], [[0.0, 0, 0], [0.0, 0, 0]]],
                arm_pos_half_cycle_ago=[[0.3, -0.3], [0.2, -0.2]],
                thigh_pos_half_cycle_ago=[[-0.2, 0.1], [-0.25, -0.25]], history_ready=[1, 0])
    # env 0 is a perfect half-cycle mirror of itself; env 1 has no history yet
    close(R.arm_speed_asymmetry_intent(s, g, CFG), [0.0, 0.0])
    close(R.arm_position_asymmetry_intent(s, g, CFG), [0.0, 0.0])
    close(R.thigh_asymmetry_intent(s, g, CFG), [0.0, 0.0])
    close(R.arm_same_direction_intent(s, g, CFG), [math.hypot(0.5, 0.2), 0.0])
    horizontal = math.hypot(1.0, 0.1) * math.hypot(0.5, 0.1)
    close(R.arm_counter_swing_intent(s, g, CFG), [(0.5 - 0.01) / (horizontal + 0.1), 0.0])
    # about the defaults: arm (-0.3, 0.3), thigh (0.35, 0.05): |-0.3 - 0.075| + |0.3 - 0.525|
    close(R.arm_thigh_angle_mismatch_intent(s, g, CFG), [0.375 + 0.225, 0.4])
    close(R.arm_thigh_velocity_agreement_intent(s, g, CFG), [2 / 3 + 2 / 3, 0.0])


def test_every_term_is_registered_in_both_forms():
    for form in ("intent", "literal"):
        functions = {name: R.term_function(name, form) for name in TERM_NAMES}
        assert all(callable(f) for f in functions.values())
    assert R.term_function("thigh_asymmetry", "intent") is not R.term_function("thigh_asymmetry", "literal")
    assert R.term_function("joint_pos", "intent") is R.term_function("joint_pos", "literal")


class ReadRecorder:
    """A RewardsConfig stand-in that notes which fields a term reads."""

    def __init__(self, cfg: RewardsConfig) -> None:
        self.cfg, self.read = cfg, set()

    def __getattr__(self, name: str) -> object:
        self.read.add(name)
        return getattr(self.cfg, name)


def test_each_term_reads_the_parameters_declared_with_it_and_no_other():
    s, g = state(), signals()
    for term in REWARD_TABLE:
        read = set()
        for form in ("intent", "literal"):
            recorder = ReadRecorder(CFG)
            R.term_function(term.name, form)(s, g, recorder)
            read |= recorder.read
        # the manager reads these two for the term: it samples Eq. 2's xi and resolves the splay joints
        assert read == set(term.params) - {"perturbation_sigma", "splay_joints"}, term.name
    settings = {"weights", "coordination_form", "arm_and_coordination", "only_positive_rewards"}
    declared = {name for term in REWARD_TABLE for name in term.params}
    assert declared | settings == set(RewardsConfig.__dataclass_fields__), "a parameter no term declares"


def test_every_term_function_is_in_the_table():
    registered = {R.term_function(name, form) for name in TERM_NAMES for form in ("intent", "literal")}
    term_like = {f for name, f in vars(R).items() if inspect.isfunction(f) and not name.startswith("_")
                 and list(inspect.signature(f).parameters) == ["s", "m", "c"]}
    assert term_like == registered


def test_the_docs_tables_are_the_declared_table():
    docs = (Path(__file__).resolve().parents[2] / "docs" / "rewards.md").read_text().splitlines()
    for paper in (False, True):
        rows = R.table_rows(paper)
        assert len(rows) == sum(term.paper == paper for term in REWARD_TABLE)
        missing = [row for row in rows if row not in docs]
        assert not missing, f"docs/rewards.md lacks (python -c 'from hiwalk.train.rewards import table_rows; " \
                            f"print(*table_rows({paper}), sep=chr(10))'): {missing[0]}"


# ---------------------------------------------------------------- gait history

def test_history_interpolates_half_a_cycle_and_reports_readiness():
    history = R.GaitHistory(2, "cpu", DT, CYCLE)
    for step in range(20):
        ramp = torch.tensor([[float(step), 2.0 * step]] * 2)
        out = history.push(state(arm_pos=ramp, thigh_pos=-ramp, hand_vel=torch.full((2, 2, 3), 0.5)))
        assert bool(out.history_ready.all()) == (step >= 13)   # 12.5 steps back needs the sample 13 steps back
    close(out.arm_pos_half_cycle_ago[0], [19 - 12.5, 2 * (19 - 12.5)])
    close(out.thigh_pos_half_cycle_ago[0], [-(19 - 12.5), -2 * (19 - 12.5)])
    close(out.hand_speed_rms, [[math.sqrt(0.75)] * 2] * 2)


def test_history_rms_speed_uses_the_episode_so_far_after_a_reset():
    history = R.GaitHistory(2, "cpu", DT, CYCLE)
    history.push(state(hand_vel=[[[3.0, 0, 0], [0, 0, 0]]] * 2))
    history.reset(torch.tensor([1]))
    out = history.push(state(hand_vel=[[[0.0, 4.0, 0], [0, 0, 0]]] * 2))
    close(out.hand_speed_rms[:, 0], [math.sqrt((9 + 16) / 2), 4.0])
    assert not out.history_ready.any()


def test_history_cycle_mean_velocity_is_over_the_last_cycle_and_the_episode_after_a_reset():
    history = R.GaitHistory(2, "cpu", DT, CYCLE)   # a 25-step window
    for step in range(40):   # vx ramps 0..39, vy constant, wz alternating: a swaying but steady turn
        mean = history.push(state(base_lin_vel=[[float(step), 0.2, 9.0]] * 2,
                                  base_ang_vel=[[5.0, 5.0, 0.5 + (-1) ** step]] * 2)).cycle_mean_velocity
    close(mean[0], [sum(range(15, 40)) / 25, 0.2, 0.5 - 1 / 25])   # z velocity and roll/pitch rates left out
    history.reset(torch.tensor([1]))
    mean = history.push(state(base_lin_vel=[[1.0, 0.0, 0.0]] * 2,
                              base_ang_vel=[[0.0, 0.0, 0.3]] * 2)).cycle_mean_velocity
    close(mean[1], [1.0, 0.0, 0.3])


def test_history_stance_share_is_each_foot_s_share_of_the_last_cycle_and_ready_after_one():
    history = R.GaitHistory(2, "cpu", DT, CYCLE)   # a 25-step window
    for step in range(30):   # the left foot down 3 steps in 5, the right 2 in 5
        down = step % 5 < 3
        out = history.push(state(foot_contact=[[down, not down]] * 2))
        assert bool(out.cycle_ready.all()) == (step >= 24)
    close(out.cycle_stance_share, [[0.6, 0.4]] * 2)
    history.reset(torch.tensor([1]))
    out = history.push(state(foot_contact=[[True, False]] * 2))
    close(out.cycle_stance_share[1], [1.0, 0.0])
    assert out.cycle_ready.tolist() == [True, False]


def swing(anti_phase_arms: bool, steps: int = 75) -> dict[str, float]:
    """Episode sums of the Eq. 1-9 terms for a sine gait: thighs alternate, arms in or against phase."""
    manager = R.RewardManager(replace(CFG, weights={k: 1.0 for k in ARM_AND_COORDINATION_WEIGHTS},
                                            perturbation_gamma=0.0, only_positive_rewards=False),
                              1, "cpu", DT, CYCLE, torch.Generator().manual_seed(0), policy_joint_names=NAMES)
    thigh_amp, reach = 0.2, 0.267
    omega = 2 * math.pi / CYCLE
    for step in range(steps):
        phase = omega * step * DT
        left, left_rate = thigh_amp * math.sin(phase), thigh_amp * omega * math.cos(phase)
        thigh, thigh_rate = torch.tensor([[left, -left]]), torch.tensor([[left_rate, -left_rate]])
        # The right arm follows the left thigh; the left arm follows the right thigh (anti-phase) or the left.
        sign = -1.0 if anti_phase_arms else 1.0
        arm = torch.tensor([[1.5 * sign * left, 1.5 * left]])
        arm_rate = torch.tensor([[1.5 * sign * left_rate, 1.5 * left_rate]])
        hand = torch.zeros(1, 2, 3)
        hand[0, :, 0] = -reach * arm_rate[0]           # negative pitch swings the hand forward
        manager.compute(state(1, arm_pos=arm, arm_vel=arm_rate, thigh_pos=thigh - 0.25, thigh_vel=thigh_rate,
                              hand_vel=hand))
    return manager.reset([0])


def test_intent_forms_prefer_anti_phase_arm_swing():
    natural, in_phase = swing(True), swing(False)
    for name in ("arm_speed_asymmetry", "arm_position_asymmetry", "arm_same_direction",
                 "arm_thigh_angle_mismatch"):
        assert natural[name] < 0.2 * in_phase[name], name
    for name in ("arm_counter_swing", "arm_thigh_velocity_agreement"):
        assert natural[name] > 0.5 and in_phase[name] < 0.1 * natural[name], name
    # legs alternate in both gaits: the half-cycle comparison sees a symmetric gait, the literal one would not
    assert natural["thigh_asymmetry"] < 0.05 * 0.2 * 75 * DT
    weights = ARM_AND_COORDINATION_WEIGHTS
    total = {k: sum(weights[n] * v for n, v in gait.items()) for k, gait in (("natural", natural),
                                                                              ("in_phase", in_phase))}
    assert total["natural"] > total["in_phase"]


# ---------------------------------------------------------------- the manager

def manager(cfg: RewardsConfig, n: int, seed: int = 0) -> R.RewardManager:
    return R.RewardManager(cfg, n, "cpu", DT, CYCLE, torch.Generator().manual_seed(seed),
                           policy_joint_names=NAMES)


def test_compute_is_the_weighted_sum_times_dt_clipped_at_zero():
    s = state(command=[[0.4, 0, 0], [0.0, 0, 0]], base_lin_vel=[[0.3, 0.1, 0], [0, 0, 0]],
              body_contact=[1, 2])
    weights = {"tracking_lin_vel": 2.0, "collision": -1.0}
    raw = manager(replace(CFG, weights=weights, only_positive_rewards=False), 2).compute(s)
    close(raw, [(2 * math.exp(-0.1) - 1) * DT, (2 - 2) * DT])
    s.body_contact = torch.tensor([3, 3])
    clipped = manager(replace(CFG, weights=weights), 2).compute(s)
    close(clipped, [0.0, 0.0])


def test_episode_sums_accumulate_and_reset_per_env():
    cfg = replace(CFG, weights={"collision": -1.0, "base_height": 0.5}, only_positive_rewards=False)
    m = manager(cfg, 3)
    s = state(3, body_contact=[0, 1, 2], base_height=[0.46, 0.45, 0.46])
    for _ in range(3):
        m.compute(s)
    assert m.term_names == ["base_height", "collision"]
    logged = m.reset(torch.tensor([1]))
    assert logged == pytest.approx({"collision": -3 * DT, "base_height": 3 * 0.5 * math.exp(-1) * DT},
                                   rel=1e-5)
    m.compute(s)
    logged = m.reset(torch.tensor([False, True, True]))
    assert logged == pytest.approx({"collision": -(1 + 2 * 4) / 2 * DT,
                                    "base_height": (0.5 * math.exp(-1) + 4 * 0.5) / 2 * DT}, rel=1e-5)
    assert m.reset(torch.tensor([], dtype=torch.long)) == {}
    assert m.reset([0]) == pytest.approx({"collision": 0.0, "base_height": 4 * 0.5 * DT}, rel=1e-5)


def test_xi_has_the_configured_statistics_and_enters_scaled_by_gamma():
    n, sigma = 20000, 0.3
    weights = {"arm_swing_speed": 1.0}

    def arm_reward(gamma: float, seed: int = 7) -> torch.Tensor:
        cfg = RewardsConfig(weights=weights, perturbation_gamma=gamma, perturbation_sigma=sigma,
                            only_positive_rewards=False)
        return manager(cfg, n, seed).compute(state(n)) / DT

    no_noise = arm_reward(0.0)
    xi_half = (arm_reward(0.5) - no_noise) / 0.5
    xi_one = arm_reward(1.0) - no_noise
    torch.testing.assert_close(xi_half, xi_one, atol=1e-5, rtol=1e-5)   # gamma scales one and the same xi
    assert abs(xi_one.mean().item()) < 4 * sigma / math.sqrt(n)
    assert xi_one.std().item() == pytest.approx(sigma, rel=0.03)
    assert not torch.allclose(xi_one, arm_reward(1.0, seed=8) - no_noise)   # drawn from the given generator


def test_xi_is_fresh_every_step_and_absent_when_standing():
    cfg = RewardsConfig(weights={"arm_swing_speed": 1.0}, only_positive_rewards=False)
    m = manager(cfg, 4)
    s = state(4, standing=[0, 0, 1, 1])
    first, second = m.compute(s), m.compute(s)
    assert not torch.equal(first[:2], second[:2])
    close(first[2:], [0.0, 0.0])


def test_standing_commands_zero_every_arm_and_coordination_term():
    for form in ("intent", "literal"):
        cfg = RewardsConfig(weights={k: 1.0 for k in ARM_AND_COORDINATION_WEIGHTS}, coordination_form=form,
                            only_positive_rewards=False)
        m = manager(cfg, 2)
        swinging = dict(hand_vel=[[[1.0, 0, 0], [-1.0, 0, 0]]] * 2, arm_pos=[[0.3, -0.3]] * 2,
                        arm_vel=[[2.0, -2.0]] * 2, thigh_vel=[[-1.0, 1.0]] * 2, thigh_pos=[[0.0, -0.5]] * 2)
        for _ in range(20):
            reward = m.compute(state(2, standing=[1, 0], **swinging))
        assert reward[0].item() == 0.0 and reward[1].item() != 0.0


def test_literal_form_is_selectable():
    s = state(thigh_pos=[[0.1, -0.3], [-0.25, -0.25]])
    literal = manager(replace(CFG, weights={"thigh_asymmetry": -1.0}, coordination_form="literal",
                                    only_positive_rewards=False), 2)
    intent = manager(replace(CFG, weights={"thigh_asymmetry": -1.0}, only_positive_rewards=False), 2)
    close(literal.compute(s), [-0.4 * DT, 0.0])
    close(intent.compute(s), [0.0, 0.0])    # no half-cycle history yet


def test_ablation_switch_removes_every_eq_1_to_9_term():
    on, off = manager(RewardsConfig(), 2), manager(RewardsConfig(arm_and_coordination=False), 2)
    assert set(on.term_names) == set(TERM_NAMES)
    assert set(off.term_names) == set(LOCOMOTION_WEIGHTS)
    s = state(hand_vel=[[[0.8, 0, 0], [-0.8, 0, 0]]] * 2)
    assert not torch.allclose(on.compute(s), off.compute(s))


@pytest.mark.parametrize("kwargs, message", [
    ({"weights": {"feet_swing": 1.0}}, "rewards.weights.feet_swing: unknown reward term"),
    ({"perturbation_sigma": -0.1}, "rewards.perturbation_sigma: expected greater than or equal to 0, got -0.1"),
    ({"weights": {"collision": "big"}}, "rewards.weights.collision: expected a valid number, got 'big'"),
    ({"coordination_form": "poetic"}, "rewards.coordination_form: expected 'intent' or 'literal', got 'poetic'"),
    ({"arm_and_coordination": "no"}, "rewards.arm_and_coordination: expected a valid boolean, got 'no'"),
    ({"feet_min_distance": 0.3}, "rewards.feet_max_distance: expected more than feet_min_distance"),
    ({"soft_torque_limit": 1.5}, "rewards.soft_torque_limit: expected less than or equal to 1, got 1.5"),
    ({"splay_joints": (("l_hip_roll",), ("r_hip_roll", "r_hip_yaw"))}, "rewards.splay_joints: expected"),
])
def test_bad_config_values_raise_one_line_errors(kwargs: dict, message: str):
    with pytest.raises(RewardsConfigError) as error:
        RewardsConfig(**kwargs)
    assert str(error.value).startswith(message) and "\n" not in str(error.value)


def test_bad_values_set_after_construction_are_caught_by_the_manager():
    cfg = replace(RewardsConfig(), splay_joints=(("l_hip_roll", "waist_yaw"), ("r_hip_roll", "r_hip_yaw")))
    with pytest.raises(RewardsConfigError, match=r"rewards\.splay_joints: unknown joint 'waist_yaw'"):
        manager(cfg, 1)
    cfg.perturbation_sigma = -1.0
    with pytest.raises(RewardsConfigError, match=r"rewards\.perturbation_sigma"):
        manager(cfg, 1)
    with pytest.raises(RewardsConfigError, match="every term weight is 0"):
        manager(RewardsConfig(weights={"collision": 0.0}), 1)
