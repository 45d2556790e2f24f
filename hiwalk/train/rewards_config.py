"""The reward table: every term declared once (REWARD_TABLE: its function, weight and parameters), and
RewardsConfig, the validated settings: a weight per term and every term parameter, with the paper's symbols.

Weights follow the mjlab convention: a term returns an unweighted measure and its weight carries the sign,
so the paper's penalties `R = -lambda * |...|` appear here as negative weights `-lambda`. A term whose weight
is 0, or that is missing from `weights`, is not computed. docs/rewards.md explains every value.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Literal

from pydantic import AfterValidator, Field, ValidationInfo, field_validator

from hiwalk.train.sections import ConfigError, Flag, Name, Number, section

COORDINATION_FORMS = ("intent", "literal")


@dataclass(frozen=True)
class RewardTerm:
    """One term of the reward table, declared once (mjlab's RewardTermCfg): the function computing it,
    `hiwalk.train.rewards.<name>` (the paper's terms: `<name>_intent` and `<name>_literal`), its default weight
    (the sign included), the RewardsConfig parameters it reads, and whether it is one of the paper's Eq. 1-9
    (two forms; removed by the arm ablation). The registry, the default weights and docs/rewards.md's tables
    derive from REWARD_TABLE."""

    name: str
    weight: float
    params: tuple[str, ...] = ()
    paper: bool = False


ARM_SPEED = ("arm_speed_min", "arm_speed_max", "arm_speed_opt", "arm_speed_penalty", "arm_speed_rise",
             "arm_speed_fall", "perturbation_gamma", "perturbation_sigma")

# Humanoid-Gym's XBot-L locomotion weights (feet_contact_forces included) and legged_gym's joint-limit terms,
# then the paper's Eq. 1-9: small next to locomotion (their positive part peaks at 0.5 against about 10) so
# that walking is learned first and the arms are shaped on top of it. The order is the sum's.
REWARD_TABLE: tuple[RewardTerm, ...] = (
    RewardTerm("joint_pos", 1.2),
    RewardTerm("feet_clearance", 1.0, ("feet_clearance_target", "feet_clearance_tolerance")),
    # the gait reference lifts a swing foot 1.9 cm, below feet_clearance's 3-5 cm band: fresh runs shuffled,
    # their feet on the floor, for 1,400 iterations, and could walk forward but not turn or side-step
    RewardTerm("swing_foot_lift", 1.0, ("feet_clearance_target",)),
    RewardTerm("feet_contact_number", 1.2),
    RewardTerm("feet_air_time", 1.0, ("feet_air_time_max",)),
    # feet_contact_number pays 0.78 for a foot down while standing; stepping in place after a stop still paid,
    # and v2 took 2-3.5 s to stand still (the arms swinging with the steps); at -1 v3 still did
    RewardTerm("stand_still", -3.0),
    RewardTerm("standing_arm_speed", -0.4),
    RewardTerm("standing_arm_pose", -1.0),
    RewardTerm("foot_slip", -0.05),
    RewardTerm("feet_distance", 0.2, ("feet_min_distance", "feet_max_distance", "distance_side_allowance")),
    RewardTerm("knee_distance", 0.2, ("knee_min_distance", "knee_max_distance", "distance_side_allowance")),
    RewardTerm("arm_swing_excess", -10.0, ("arm_swing_half_range",)),
    # v3's right foot was down 10-15 points of the cycle longer than its left (gait symmetry index 11-12 %)
    RewardTerm("stance_share_asymmetry", -2.0),
    RewardTerm("tracking_lin_vel", 1.5, ("tracking_sharpness",)),
    RewardTerm("tracking_ang_vel", 2.0, ("tracking_sharpness",)),
    # v2 drifted 0.1 rad/s walking straight and side-stepped at half the command with these three alone; v3
    # (these at 1.0) still side-stepped at half; v4 doubled them, the linear one first
    RewardTerm("tracking_cycle_lin_vel", 2.0, ("cycle_tracking_lin_scale",)),
    RewardTerm("tracking_cycle_ang_vel", 2.0, ("cycle_tracking_ang_scale",)),
    RewardTerm("vel_mismatch", 0.5),
    RewardTerm("low_speed", 0.2),
    RewardTerm("track_vel_hard", 1.0),
    RewardTerm("default_joint_pos", 0.5, ("splay_joints", "splay_turn_allowance", "splay_side_allowance")),
    RewardTerm("orientation", 1.0),
    RewardTerm("base_height", 0.2, ("base_height_target",)),
    RewardTerm("base_acc", 0.2, ("base_acc_sharpness",)),
    RewardTerm("action_smoothness", -0.002),
    RewardTerm("torques", -1e-5),
    RewardTerm("dof_vel", -5e-4),
    RewardTerm("dof_acc", -1e-7),
    RewardTerm("collision", -1.0),
    RewardTerm("feet_contact_forces", -0.01, ("feet_max_contact_force",)),
    RewardTerm("dof_pos_limits", -10.0, ("soft_position_limit",)),
    RewardTerm("dof_vel_limits", -1.0, ("soft_velocity_limit",)),
    RewardTerm("torque_limits", -0.1, ("soft_torque_limit",)),
    RewardTerm("arm_swing_speed", 0.3, ARM_SPEED, paper=True),             # Eq. 1-2, the weight of R_arm
    RewardTerm("arm_speed_asymmetry", -0.1, paper=True),                   # Eq. 3, -lambda_1
    RewardTerm("arm_position_asymmetry", -0.2, paper=True),                # Eq. 4, -lambda_2
    RewardTerm("arm_same_direction", -0.1, paper=True),                    # Eq. 5, -lambda_3
    RewardTerm("thigh_asymmetry", -1.0, paper=True),                       # Eq. 6, -lambda_4 (v4; -0.2 before)
    RewardTerm("arm_counter_swing", 0.1, ("counter_swing_softening",), paper=True),   # Eq. 7, lambda_5
    # Eq. 8, lambda_6 (negative: the equation measures mismatch)
    RewardTerm("arm_thigh_angle_mismatch", -0.2, ("angle_ratio_left_arm", "angle_ratio_right_arm"), paper=True),
    RewardTerm("arm_thigh_velocity_agreement", 0.1,                        # Eq. 9, lambda_7
               ("velocity_ratio_left_arm", "velocity_ratio_right_arm", "velocity_agreement_softening"),
               paper=True),
)

TERMS: dict[str, RewardTerm] = {term.name: term for term in REWARD_TABLE}
TERM_NAMES: tuple[str, ...] = tuple(TERMS)


class RewardsConfigError(ConfigError):
    """A reward setting that cannot be used; the message is one line naming the field."""


def _known_term(name: str) -> str:
    if name not in TERM_NAMES:
        raise ValueError(f"unknown reward term (expected one of {', '.join(TERM_NAMES)})")
    return name


def _equal_sized(groups: tuple[tuple[str, ...], ...]) -> tuple[tuple[str, ...], ...]:
    if len({len(group) for group in groups}) != 1:
        raise ValueError(f"expected equal-sized groups of joint names, one per leg, got {groups!r}")
    return groups


Positive = Annotated[Number, Field(gt=0)]
NonNegative = Annotated[Number, Field(ge=0)]
Fraction = Annotated[Number, Field(gt=0, le=1)]
JointGroups = Annotated[tuple[Annotated[tuple[Name, ...], Field(min_length=1)], ...], Field(min_length=1),
                        AfterValidator(_equal_sized)]


@section("rewards", RewardsConfigError)
class RewardsConfig:
    weights: dict[Annotated[str, AfterValidator(_known_term)], Number] = Field(
        default_factory=lambda: {term.name: term.weight for term in REWARD_TABLE},
        description="term -> weight; a term at 0 or missing is not computed")
    coordination_form: Literal["intent", "literal"] = Field(
        "intent", description="Eq. 1-9: intent (the equations' stated aim) or literal (as printed)")
    arm_and_coordination: Flag = Field(True, description="false zeroes every Eq. 1-9 term (the ablation)")
    only_positive_rewards: Flag = Field(True, description="Humanoid-Gym clips each step's total at 0")

    # Humanoid-Gym locomotion terms, scaled to the Hi (pelvis 0.46 m high at the default pose, feet 0.2 m
    # apart).
    # HG's 5 keeps 97.6 % of the term at a 0.07 m/s error: too flat to pay for the evaluation's 0.05 m/s floors,
    # which a fresh run then missed at the side-steps; 15 keeps 93 % there, and a fresh run meets them (docs/log)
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

    @field_validator("feet_max_distance", "knee_max_distance", "arm_speed_max")
    @classmethod
    def _above_its_minimum(cls, value: float, info: ValidationInfo) -> float:
        low = info.field_name.replace("_max", "_min")  # type: ignore[union-attr]
        if low in info.data and info.data[low] >= value:
            raise ValueError(f"expected more than {low} ({info.data[low]}), got {value}")
        return value

    def active_weights(self) -> dict[str, float]:
        """The non-zero weights in table order, with Eq. 1-9 removed when arm_and_coordination is off."""
        return {name: float(self.weights[name]) for name in TERM_NAMES
                if self.weights.get(name, 0.0) != 0.0
                and (self.arm_and_coordination or not TERMS[name].paper)}
