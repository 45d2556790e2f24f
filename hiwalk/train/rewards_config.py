"""The reward table: one weight per term and every term parameter, with the paper's symbols beside them.

Weights follow the mjlab convention: a term returns an unweighted measure and its weight carries the sign,
so the paper's penalties `R = -lambda * |...|` appear here as negative weights `-lambda`. A term whose weight
is 0, or that is missing from `weights`, is not computed. docs/rewards.md explains every value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any

COORDINATION_FORMS = ("intent", "literal")

# Humanoid-Gym's XBot-L locomotion weights (feet_contact_forces included) and legged_gym's joint-limit terms.
LOCOMOTION_WEIGHTS: dict[str, float] = {
    "joint_pos": 1.2,
    "feet_clearance": 1.0,
    "feet_contact_number": 1.2,
    "feet_air_time": 1.0,
    "foot_slip": -0.05,
    "feet_distance": 0.2,
    "knee_distance": 0.2,
    "tracking_lin_vel": 1.2,
    "tracking_ang_vel": 1.1,
    "vel_mismatch": 0.5,
    "low_speed": 0.2,
    "track_vel_hard": 0.5,
    "default_joint_pos": 0.5,
    "orientation": 1.0,
    "base_height": 0.2,
    "base_acc": 0.2,
    "action_smoothness": -0.002,
    "torques": -1e-5,
    "dof_vel": -5e-4,
    "dof_acc": -1e-7,
    "collision": -1.0,
    "feet_contact_forces": -0.01,
    "dof_pos_limits": -10.0,
    "dof_vel_limits": -1.0,
    "torque_limits": -0.1,
}

# The paper's Eq. 1-9. Small next to locomotion (their positive part peaks at 0.5 against about 10) so that
# walking is learned first and the arms are shaped on top of it.
ARM_AND_COORDINATION_WEIGHTS: dict[str, float] = {
    "arm_swing_speed": 0.3,                 # Eq. 1-2, the weight of R_arm
    "arm_speed_asymmetry": -0.1,            # Eq. 3, -lambda_1
    "arm_position_asymmetry": -0.2,         # Eq. 4, -lambda_2
    "arm_same_direction": -0.1,             # Eq. 5, -lambda_3
    "thigh_asymmetry": -0.2,                # Eq. 6, -lambda_4
    "arm_counter_swing": 0.1,               # Eq. 7, lambda_5
    "arm_thigh_angle_mismatch": -0.2,       # Eq. 8, lambda_6 (negative: the equation measures mismatch)
    "arm_thigh_velocity_agreement": 0.1,    # Eq. 9, lambda_7
}

TERM_NAMES: tuple[str, ...] = (*LOCOMOTION_WEIGHTS, *ARM_AND_COORDINATION_WEIGHTS)


class RewardsConfigError(ValueError):
    """A reward setting that cannot be used; the message is one line naming the field."""


def _number(default: float, *, minimum: float | None = None, positive: bool = False,
            maximum: float | None = None, symbol: str = "") -> Any:
    return field(default=default, metadata={"minimum": minimum, "positive": positive, "maximum": maximum,
                                            "symbol": symbol})


@dataclass
class RewardsConfig:
    weights: dict[str, float] = field(
        default_factory=lambda: {**LOCOMOTION_WEIGHTS, **ARM_AND_COORDINATION_WEIGHTS})
    coordination_form: str = "intent"       # "intent" (the equations' stated aim) | "literal" (as printed)
    arm_and_coordination: bool = True       # False zeroes every Eq. 1-9 term (the ablation)
    only_positive_rewards: bool = True      # Humanoid-Gym clips each step's total at 0

    # Humanoid-Gym locomotion terms, scaled to the Hi (pelvis 0.46 m high at the default pose, feet 0.2 m
    # apart).
    tracking_sharpness: float = _number(5.0, positive=True)         # exp(-error^2 * this), HG tracking_sigma
    base_height_target: float = _number(0.46, positive=True)        # m
    base_acc_sharpness: float = _number(0.03, positive=True)        # s^2/m; HG's 3 per 10 ms velocity step
    feet_clearance_target: float = _number(0.04, positive=True)     # m, swing-foot sole height (HG 0.06)
    feet_clearance_tolerance: float = _number(0.01, positive=True)  # m
    feet_air_time_max: float = _number(0.4, positive=True)          # s, air time rewarded at most (HG 0.5)
    feet_max_contact_force: float = _number(190.0, positive=True)   # N, 1.25 x the Hi's weight (HG 700 N)
    feet_min_distance: float = _number(0.15, positive=True)         # m, lateral, in the heading frame
    feet_max_distance: float = _number(0.28, positive=True)
    knee_min_distance: float = _number(0.15, positive=True)
    knee_max_distance: float = _number(0.26, positive=True)
    soft_position_limit: float = _number(0.95, positive=True, maximum=1.0)   # fraction of the range
    soft_velocity_limit: float = _number(0.9, positive=True, maximum=1.0)
    soft_torque_limit: float = _number(0.9, positive=True, maximum=1.0)
    # Hip roll and yaw per leg: default_joint_pos keeps them near the default pose (HG's yaw_roll).
    splay_joints: tuple[tuple[str, ...], ...] = (("l_hip_roll", "l_hip_yaw"), ("r_hip_roll", "r_hip_yaw"))
    # A turn is made with the hip yaw: at |wz| rad/s each step turns |wz| T/2 (gait cycle T), which the splay
    # allowance grows by (s); without it the splay term outweighs yaw tracking and the policy never turns.
    splay_turn_allowance: float = _number(0.4, minimum=0.0)
    # A sideways step of |vy| m/s moves each foot |vy| T/2 across, with hip roll at both legs: about 1 rad per
    # m/s on the Hi's 0.4 m legs at the 0.5 s cycle; without it the policy side-steps at half the command.
    splay_side_allowance: float = _number(1.0, minimum=0.0)     # s/m

    # The paper's Eq. 1-2: hand speed band and optimum. At the 0.5 s gait cycle a shoulder swing of
    # amplitude A moves the hand (0.267 m from the axis) at an RMS speed of 0.267 * A * 2 pi / 0.5 / sqrt 2:
    # 10 deg -> 0.41 m/s, 20 deg -> 0.83 m/s, 35 deg -> 1.45 m/s. v_opt matches the env's arm reference
    # (gait.arm_amplitude 0.25 rad): change them together.
    arm_speed_min: float = _number(0.4, minimum=0.0, symbol="v_min")        # m/s
    arm_speed_max: float = _number(1.45, positive=True, symbol="v_max")     # m/s
    arm_speed_opt: float = _number(0.6, minimum=0.0, symbol="v_opt")        # m/s, 14.5 deg
    arm_speed_penalty: float = _number(1.0, minimum=0.0, symbol="C")        # s/m
    arm_speed_rise: float = _number(10.0, positive=True, symbol="alpha_1")  # s/m, sigmoid slope at v_min
    arm_speed_fall: float = _number(10.0, positive=True, symbol="beta_1")   # s/m, sigmoid slope at v_max
    perturbation_gamma: float = _number(0.05, minimum=0.0, symbol="gamma")
    perturbation_sigma: float = _number(1.0, minimum=0.0, symbol="sigma")
    # Eq. 8-9: arm swing per opposite-thigh swing. Negative pitch swings both arm and thigh forward on the Hi.
    angle_ratio_left_arm: float = _number(1.5, symbol="alpha_2")    # left arm vs right thigh
    angle_ratio_right_arm: float = _number(1.5, symbol="alpha_3")   # right arm vs left thigh
    velocity_ratio_left_arm: float = _number(1.0, symbol="beta_2")
    velocity_ratio_right_arm: float = _number(1.0, symbol="beta_3")
    # Intent forms of Eq. 7 and 9 are normalised products; these keep still limbs near 0 instead of +-1.
    counter_swing_softening: float = _number(0.1, positive=True)          # (m/s)^2
    velocity_agreement_softening: float = _number(1.0, positive=True)     # (rad/s)^2

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Raise RewardsConfigError naming the first bad field; call again after editing fields in place."""
        if not isinstance(self.weights, dict):
            raise RewardsConfigError(f"rewards.weights: expected a mapping of term names to numbers, "
                                     f"got {type(self.weights).__name__}")
        for name, weight in self.weights.items():
            if name not in TERM_NAMES:
                raise RewardsConfigError(f"rewards.weights.{name}: unknown reward term "
                                         f"(expected one of {', '.join(TERM_NAMES)})")
            _check_number(f"weights.{name}", weight)
        if self.coordination_form not in COORDINATION_FORMS:
            raise RewardsConfigError(f"rewards.coordination_form: expected one of "
                                     f"{', '.join(COORDINATION_FORMS)}, got {self.coordination_form!r}")
        for name in ("arm_and_coordination", "only_positive_rewards"):
            value = getattr(self, name)
            if not isinstance(value, bool):
                raise RewardsConfigError(f"rewards.{name}: expected true or false, got {value!r}")
        for f in fields(self):
            if "positive" in f.metadata:
                _check_number(f.name, getattr(self, f.name), **{k: v for k, v in f.metadata.items()
                                                                if k != "symbol"})
        for low, high in (("feet_min_distance", "feet_max_distance"),
                          ("knee_min_distance", "knee_max_distance"), ("arm_speed_min", "arm_speed_max")):
            if getattr(self, low) >= getattr(self, high):
                raise RewardsConfigError(f"rewards.{high}: expected more than {low} ({getattr(self, low)}), "
                                         f"got {getattr(self, high)}")
        groups = self.splay_joints
        if (not isinstance(groups, (tuple, list)) or not groups
                or not all(isinstance(g, (tuple, list)) and g and all(isinstance(n, str) and n for n in g)
                           for g in groups)
                or len({len(g) for g in groups}) != 1):
            raise RewardsConfigError(f"rewards.splay_joints: expected equal-sized groups of joint names, one "
                                     f"per leg, got {groups!r}")

    def active_weights(self) -> dict[str, float]:
        """The non-zero weights in table order, with Eq. 1-9 removed when arm_and_coordination is off."""
        return {name: float(self.weights[name]) for name in TERM_NAMES
                if self.weights.get(name, 0.0) != 0.0
                and (self.arm_and_coordination or name not in ARM_AND_COORDINATION_WEIGHTS)}


def _check_number(name: str, value: object, minimum: float | None = None, positive: bool = False,
                  maximum: float | None = None) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise RewardsConfigError(f"rewards.{name}: expected a finite number, got {value!r}")
    if positive and value <= 0:
        raise RewardsConfigError(f"rewards.{name}: expected a number > 0, got {value!r}")
    if minimum is not None and value < minimum:
        raise RewardsConfigError(f"rewards.{name}: expected a number >= {minimum}, got {value!r}")
    if maximum is not None and value > maximum:
        raise RewardsConfigError(f"rewards.{name}: expected a number <= {maximum}, got {value!r}")
