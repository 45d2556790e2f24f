"""The reward table: one row a term (mjlab's RewardTermCfg), holding the term's function, its default weight
(the sign included) and the parameters it reads, together. The rows' order is the sum's; RewardsConfig's
default weights, the manager's terms and docs/rewards.md's tables all derive from it."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

from hiwalk.train import reward_terms as terms
from hiwalk.train.reward_parameters import COORDINATION_FORMS
from hiwalk.train.reward_terms import Term


@dataclass(frozen=True)
class RewardTerm:
    """One row: the term's function in each coordination form (a locomotion term's one function serves both),
    its default weight, the RewardParameters fields it reads, and whether it is one of the paper's Eq. 1-9
    (two forms; removed by the arm ablation)."""

    name: str
    weight: float
    params: tuple[str, ...]
    paper: bool
    functions: Mapping[str, Term]


def locomotion(function: Term, weight: float, params: tuple[str, ...] = ()) -> RewardTerm:
    """A row whose one function serves both coordination forms; the term is named after it."""
    functions = MappingProxyType(dict.fromkeys(COORDINATION_FORMS, function))
    return RewardTerm(function.__name__, weight, params, False, functions)


def paper(intent: Term, literal: Term, weight: float, params: tuple[str, ...] = ()) -> RewardTerm:
    """A row of the paper's Eq. 1-9: `<name>_intent` and `<name>_literal`."""
    name = intent.__name__.removesuffix("_intent")
    if (intent.__name__, literal.__name__) != (f"{name}_intent", f"{name}_literal"):
        raise TypeError(f"{intent.__name__} and {literal.__name__} are not one term's two forms")
    return RewardTerm(name, weight, params, True, MappingProxyType({"intent": intent, "literal": literal}))


ARM_SPEED = ("arm_speed_min", "arm_speed_max", "arm_speed_opt", "arm_speed_penalty", "arm_speed_rise",
             "arm_speed_fall", "perturbation_gamma", "perturbation_sigma")

# Humanoid-Gym's XBot-L locomotion weights (feet_contact_forces included) and legged_gym's joint-limit terms,
# then the paper's Eq. 1-9: small next to locomotion (their positive part peaks at 0.5 against about 10) so
# that walking is learned first and the arms are shaped on top of it. Why a weight is what it is:
# docs/rewards.md; how it came to be: docs/log/2026-12-22-house.md.
REWARD_TABLE: tuple[RewardTerm, ...] = (
    locomotion(terms.joint_pos, 1.2),
    locomotion(terms.feet_clearance, 1.0, ("feet_clearance_target", "feet_clearance_tolerance")),
    # the gait reference lifts a swing foot below feet_clearance's band: this pays the way up to it
    locomotion(terms.swing_foot_lift, 1.0, ("feet_clearance_target",)),
    locomotion(terms.feet_contact_number, 1.2),
    locomotion(terms.feet_air_time, 1.0, ("feet_air_time_max",)),
    # 3x feet_contact_number's pay for a foot down: less leaves stepping in place after a stop profitable
    locomotion(terms.stand_still, -3.0),
    locomotion(terms.standing_arm_speed, -0.4),
    locomotion(terms.standing_arm_pose, -1.0),
    locomotion(terms.foot_slip, -0.05),
    locomotion(terms.feet_distance, 0.2, ("feet_min_distance", "feet_max_distance", "distance_side_allowance")),
    locomotion(terms.knee_distance, 0.2, ("knee_min_distance", "knee_max_distance", "distance_side_allowance")),
    locomotion(terms.arm_swing_excess, -10.0, ("arm_swing_half_range",)),
    # against one foot lingering on the ground longer than the other (the evaluation's gait symmetry index)
    locomotion(terms.stance_share_asymmetry, -2.0),
    locomotion(terms.tracking_lin_vel, 1.5, ("tracking_sharpness",)),
    locomotion(terms.tracking_ang_vel, 2.0, ("tracking_sharpness",)),
    # at 2, above the instantaneous tracking: lower, a steady drift or a half-speed side-step stays cheap
    locomotion(terms.tracking_cycle_lin_vel, 2.0, ("cycle_tracking_lin_scale",)),
    locomotion(terms.tracking_cycle_ang_vel, 2.0, ("cycle_tracking_ang_scale",)),
    locomotion(terms.vel_mismatch, 0.5),
    locomotion(terms.low_speed, 0.2),
    locomotion(terms.track_vel_hard, 1.0),
    locomotion(terms.default_joint_pos, 0.5, ("splay_joints", "splay_turn_allowance", "splay_side_allowance")),
    locomotion(terms.orientation, 1.0),
    locomotion(terms.base_height, 0.2, ("base_height_target",)),
    locomotion(terms.base_acc, 0.2, ("base_acc_sharpness",)),
    locomotion(terms.action_smoothness, -0.002),
    locomotion(terms.torques, -1e-5),
    locomotion(terms.dof_vel, -5e-4),
    locomotion(terms.dof_acc, -1e-7),
    locomotion(terms.collision, -1.0),
    locomotion(terms.feet_contact_forces, -0.01, ("feet_max_contact_force",)),
    locomotion(terms.dof_pos_limits, -10.0, ("soft_position_limit",)),
    locomotion(terms.dof_vel_limits, -1.0, ("soft_velocity_limit",)),
    locomotion(terms.torque_limits, -0.1, ("soft_torque_limit",)),
    paper(terms.arm_swing_speed_intent, terms.arm_swing_speed_literal, 0.3, ARM_SPEED),     # Eq. 1-2, R_arm's weight
    paper(terms.arm_speed_asymmetry_intent, terms.arm_speed_asymmetry_literal, -0.1),       # Eq. 3, -lambda_1
    paper(terms.arm_position_asymmetry_intent, terms.arm_position_asymmetry_literal, -0.2), # Eq. 4, -lambda_2
    paper(terms.arm_same_direction_intent, terms.arm_same_direction_literal, -0.1),         # Eq. 5, -lambda_3
    paper(terms.thigh_asymmetry_intent, terms.thigh_asymmetry_literal, -1.0),               # Eq. 6, -lambda_4
    paper(terms.arm_counter_swing_intent, terms.arm_counter_swing_literal, 0.1,             # Eq. 7, lambda_5
          ("counter_swing_softening",)),
    # Eq. 8, lambda_6 (negative: the equation measures mismatch)
    paper(terms.arm_thigh_angle_mismatch_intent, terms.arm_thigh_angle_mismatch_literal, -0.2,
          ("angle_ratio_left_arm", "angle_ratio_right_arm")),
    # Eq. 9, lambda_7
    paper(terms.arm_thigh_velocity_agreement_intent, terms.arm_thigh_velocity_agreement_literal, 0.1,
          ("velocity_ratio_left_arm", "velocity_ratio_right_arm", "velocity_agreement_softening")),
)

TERMS: dict[str, RewardTerm] = {term.name: term for term in REWARD_TABLE}
TERM_NAMES: tuple[str, ...] = tuple(TERMS)


def term_function(name: str, coordination_form: str) -> Term:
    """The function computing term `name`; Eq. 1-9 come in the chosen form."""
    return TERMS[name].functions[coordination_form]
