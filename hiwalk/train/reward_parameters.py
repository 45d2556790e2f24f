"""The reward terms' parameters: each a typed, bounded field with its default and meaning (the paper's symbols
where it has them). A term reads its own from `c`; the reward table names which (reward_table.py); torch-free,
so that the training config loads without torch."""

from __future__ import annotations

from typing import Annotated

from pydantic import AfterValidator, Field
from pydantic.dataclasses import dataclass

from hiwalk.train.sections import Name, Number

COORDINATION_FORMS = ("intent", "literal")  # Eq. 1-9 as the equations mean them, or as printed


def _equal_sized(groups: tuple[tuple[str, ...], ...]) -> tuple[tuple[str, ...], ...]:
    if len({len(group) for group in groups}) != 1:
        raise ValueError(f"expected equal-sized groups of joint names, one per leg, got {groups!r}")
    return groups


Positive = Annotated[Number, Field(gt=0)]
NonNegative = Annotated[Number, Field(ge=0)]
Fraction = Annotated[Number, Field(gt=0, le=1)]
JointGroups = Annotated[tuple[Annotated[tuple[Name, ...], Field(min_length=1)], ...], Field(min_length=1),
                        AfterValidator(_equal_sized)]


@dataclass
class RewardParameters:
    # Humanoid-Gym locomotion terms, scaled to the Hi (pelvis 0.46 m high at the default pose, feet 0.2 m
    # apart).
    # 15, not HG's 5: at 5 the term keeps 97.6 % at a 0.07 m/s error, too flat to pay for the 0.05 m/s floors
    tracking_sharpness: Positive = Field(15.0, description="exp(-error^2 * this), HG tracking_sigma (HG: 5)")
    # twice the evaluation's floors (0.05 m/s, 0.1 rad/s): the term is 0.61 at a floor, 0.14 at four of them
    cycle_tracking_lin_scale: Positive = Field(0.1, description="m/s, exp(-|cycle-mean error| / this)")
    cycle_tracking_ang_scale: Positive = Field(0.2, description="rad/s, exp(-|cycle-mean error| / this)")
    base_height_target: Positive = Field(0.46, description="m")
    base_acc_sharpness: Positive = Field(0.03, description="s^2/m; HG's 3 per 10 ms velocity step")
    feet_clearance_target: Positive = Field(0.04, description="m, swing-foot sole height (HG 0.06)")
    feet_clearance_tolerance: Positive = Field(0.01, description="m")
    feet_air_time_max: Positive = Field(0.4, description="s, air time rewarded at most (HG 0.5)")
    feet_max_contact_force: Positive = Field(190.0, description="N, 1.25 x the Hi's weight (HG 700 N)")
    feet_min_distance: Positive = Field(0.15, description="m, lateral, in the heading frame")
    feet_max_distance: Positive = Field(0.28, description="m")
    knee_min_distance: Positive = Field(0.15, description="m")
    knee_max_distance: Positive = Field(0.26, description="m")
    arm_swing_half_range: Positive = Field(
        0.28, description="rad, arm swing about the default pose left free (16 deg: the floor's 35 deg span, less "
                          "a margin)")
    distance_side_allowance: NonNegative = Field(
        0.5, description="s, both bands' upper edges widen by this times |cmd_vy| (the gait cycle: one stride)")
    soft_position_limit: Fraction = Field(0.95, description="fraction of the range")
    soft_velocity_limit: Fraction = Field(0.9, description="fraction of the velocity limit")
    soft_torque_limit: Fraction = Field(0.9, description="fraction of the effort limit")
    splay_joints: JointGroups = Field((("l_hip_roll", "l_hip_yaw"), ("r_hip_roll", "r_hip_yaw")),
                                      description="hip roll and yaw per leg: default_joint_pos keeps them near "
                                                  "the default pose (HG's yaw_roll)")
    # A turn is made with the hip yaw: at |wz| rad/s each step turns |wz| T/2 (gait cycle T), which the splay
    # allowance grows by (s); without it the splay term outweighs yaw tracking and the policy never turns.
    splay_turn_allowance: NonNegative = Field(0.4, description="s, splay allowed per rad/s of commanded turn")
    # A sideways step of |vy| m/s moves each foot |vy| T/2 across, with hip roll at both legs: about 1 rad per
    # m/s on the Hi's 0.4 m legs at the 0.5 s cycle; without it the policy side-steps at half the command.
    splay_side_allowance: NonNegative = Field(1.0, description="s/m, splay allowed per m/s of sideways command")

    # The paper's Eq. 1-2: hand speed band and optimum. At the 0.5 s gait cycle a shoulder swing of
    # amplitude A moves the hand (0.267 m from the axis) at an RMS speed of 0.267 * A * 2 pi / 0.5 / sqrt 2:
    # 10 deg -> 0.41 m/s, 20 deg -> 0.83 m/s, 35 deg -> 1.45 m/s. v_opt matches the env's arm reference
    # (gait.arm_amplitude 0.25 rad): change them together.
    arm_speed_min: NonNegative = Field(0.4, description="v_min, m/s")
    arm_speed_max: Positive = Field(1.45, description="v_max, m/s")
    arm_speed_opt: NonNegative = Field(0.6, description="v_opt, m/s (14.5 deg)")
    arm_speed_penalty: NonNegative = Field(1.0, description="C, s/m")
    arm_speed_rise: Positive = Field(10.0, description="alpha_1, s/m, sigmoid slope at v_min")
    arm_speed_fall: Positive = Field(10.0, description="beta_1, s/m, sigmoid slope at v_max")
    perturbation_gamma: NonNegative = Field(0.05, description="gamma, weight of Eq. 2's noise xi")
    perturbation_sigma: NonNegative = Field(1.0, description="sigma, std of Eq. 2's noise xi")
    # Eq. 8-9: arm swing per opposite-thigh swing. Negative pitch swings both arm and thigh forward on the Hi.
    angle_ratio_left_arm: Number = Field(1.5, description="alpha_2, left arm vs right thigh")
    angle_ratio_right_arm: Number = Field(1.5, description="alpha_3, right arm vs left thigh")
    velocity_ratio_left_arm: Number = Field(1.0, description="beta_2")
    velocity_ratio_right_arm: Number = Field(1.0, description="beta_3")
    # Intent forms of Eq. 7 and 9 are normalised products; these keep still limbs near 0 instead of +-1.
    counter_swing_softening: Positive = Field(0.1, description="(m/s)^2, Eq. 7 intent")
    velocity_agreement_softening: Positive = Field(1.0, description="(rad/s)^2, Eq. 9 intent")
