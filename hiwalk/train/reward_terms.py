"""The reward terms: each a small pure function of the batched state that measures one thing the walk should do.

Each is `term(s, m, c) -> (N,)` over the batched state, of the env's
`RewardState` `s`, the manager's `ManagerSignals` `m` (gait history, reward noise, joint groups) and the reward
parameters `c`; it returns an unweighted measure, its docstring gives the equation, and the weight in the
reward table (reward_table.py) carries the sign (mjlab style). The locomotion terms are Humanoid-Gym's; the
arm and coordination terms are the paper's Eq. 1-9, each in an "intent" and a "literal" form (docs/rewards.md
explains the difference). Left/right pairs are (L, R) along dim 1.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

try:
    import torch
except ImportError:  # `hiwalk-train --list-config` reads the reward table, whose rows hold these, without torch
    torch = None  # type: ignore[assignment]

from hiwalk.train.reward_parameters import RewardParameters

# A yz-plane mirror maps a right-hand velocity in the base frame onto the left side.
_SAGITTAL_MIRROR = (1.0, -1.0, 1.0)


@dataclass
class RewardState:
    """What the env measures every policy step; all (N, ...) float32 torch tensors unless noted."""

    dt: float                           # policy step (s)
    command: torch.Tensor               # (N, 3) vx, vy (m/s), wz (rad/s) in the base frame
    base_lin_vel: torch.Tensor          # (N, 3) pelvis, base frame, m/s
    base_ang_vel: torch.Tensor          # (N, 3) pelvis, base frame, rad/s
    projected_gravity: torch.Tensor     # (N, 3) gravity unit vector in the base frame
    base_height: torch.Tensor           # (N,) pelvis height above the floor (m)
    base_lin_acc: torch.Tensor          # (N, 3) world frame, m/s^2 (finite difference of velocity)
    base_quat: torch.Tensor             # (N, 4) pelvis orientation in the world, w x y z (for the heading)
    joint_pos: torch.Tensor             # (N, 14) policy joints in action order, rad
    joint_vel: torch.Tensor             # (N, 14) rad/s
    joint_acc: torch.Tensor             # (N, 14) rad/s^2 (finite difference)
    default_joint_pos: torch.Tensor     # (14,)
    ref_joint_pos: torch.Tensor         # (N, 14) gait reference trajectory, absolute positions
    joint_torque: torch.Tensor          # (N, 14) Nm
    position_limits: torch.Tensor       # (14, 2) lower, upper
    velocity_limits: torch.Tensor       # (14,)
    effort_limits: torch.Tensor         # (14,)
    actions: torch.Tensor               # (N, 14)
    last_actions: torch.Tensor          # (N, 14)
    last_last_actions: torch.Tensor     # (N, 14)
    foot_pos: torch.Tensor              # (N, 2, 3) sole sites, world
    foot_vel: torch.Tensor              # (N, 2, 3) world
    foot_contact: torch.Tensor          # (N, 2) bool
    foot_contact_force: torch.Tensor    # (N, 2) normal force, N
    feet_air_time: torch.Tensor         # (N, 2) s in the air so far; on a touchdown step it still holds the
                                        # finished swing's air time (reset after the rewards are computed)
    first_contact: torch.Tensor         # (N, 2) bool, touchdown on this step
    knee_pos: torch.Tensor              # (N, 2, 3) world
    stance_mask: torch.Tensor           # (N, 2) bool, contact expected by the gait phase (both for standing)
    gait_phase: torch.Tensor            # (N,) in [0, 1)
    body_contact: torch.Tensor          # (N,) int, non-foot collision geoms touching the floor
    hand_vel: torch.Tensor              # (N, 2, 3) hand site velocity relative to the pelvis, in the base
                                        # frame: the paper's v_arm
    arm_pos: torch.Tensor               # (N, 2) shoulder pitch, rad: theta_arm
    arm_vel: torch.Tensor               # (N, 2) rad/s: omega_arm
    thigh_pos: torch.Tensor             # (N, 2) hip pitch, rad: theta_leg
    thigh_vel: torch.Tensor             # (N, 2) rad/s: omega_leg
    arm_default_pos: torch.Tensor       # (2,) shoulder pitch defaults
    thigh_default_pos: torch.Tensor     # (2,) hip pitch defaults
    standing: torch.Tensor              # (N,) bool, the command is a standing command


@dataclass(frozen=True)
class ManagerSignals:
    """What the manager adds to the env's state: signals half a gait cycle ago, reward noise, joint groups."""

    arm_pos_half_cycle_ago: torch.Tensor    # (N, 2)
    thigh_pos_half_cycle_ago: torch.Tensor  # (N, 2)
    hand_vel_half_cycle_ago: torch.Tensor   # (N, 2, 3)
    history_ready: torch.Tensor             # (N,) bool, the episode is at least half a cycle old
    hand_speed_rms: torch.Tensor            # (N, 2) over the last gait cycle (or the episode so far)
    cycle_mean_velocity: torch.Tensor       # (N, 3) base vx, vy, wz averaged like hand_speed_rms
    cycle_stance_share: torch.Tensor        # (N, 2) share of the last gait cycle each foot was down
    cycle_ready: torch.Tensor               # (N,) bool, the episode is at least one whole cycle old
    xi: torch.Tensor                        # (N,) xi ~ N(0, sigma^2) of Eq. 2
    splay_joints: torch.Tensor              # (legs, joints per leg) action indices of cfg.splay_joints


Term = Callable[[RewardState, ManagerSignals, RewardParameters], "torch.Tensor"]


# ---------------------------------------------------------------- Humanoid-Gym locomotion terms

def tracking_lin_vel(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """exp(-k |cmd_xy - v_xy|^2), k = tracking_sharpness."""
    error = torch.sum(torch.square(s.command[:, :2] - s.base_lin_vel[:, :2]), dim=1)
    return torch.exp(-error * c.tracking_sharpness)


def tracking_ang_vel(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """exp(-k (cmd_wz - w_z)^2)."""
    return torch.exp(-torch.square(s.command[:, 2] - s.base_ang_vel[:, 2]) * c.tracking_sharpness)


def tracking_cycle_lin_vel(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """exp(-|cmd_xy - mean v_xy| / s_v), the mean over the last gait cycle, s_v = cycle_tracking_lin_scale:
    what the evaluation scores. The instantaneous terms above mostly see the swing within a step; a steady bias
    (a drift sideways, a side-step at half the command) is small beside it there, and plain here."""
    error = torch.linalg.vector_norm(s.command[:, :2] - m.cycle_mean_velocity[:, :2], dim=1)
    return torch.exp(-error / c.cycle_tracking_lin_scale)


def tracking_cycle_ang_vel(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """exp(-|cmd_wz - mean w_z| / s_w), the mean over the last gait cycle, s_w = cycle_tracking_ang_scale."""
    return torch.exp(-torch.abs(s.command[:, 2] - m.cycle_mean_velocity[:, 2]) / c.cycle_tracking_ang_scale)


def vel_mismatch(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """(exp(-10 v_z^2) + exp(-5 |w_xy|)) / 2: no bouncing, no rocking."""
    lin = torch.exp(-torch.square(s.base_lin_vel[:, 2]) * 10.0)
    ang = torch.exp(-torch.linalg.vector_norm(s.base_ang_vel[:, :2], dim=1) * 5.0)
    return (lin + ang) / 2.0


def low_speed(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """1.2 if 0.5 |cmd_x| <= |v_x| <= 1.2 |cmd_x|, -1 if slower, 0 if faster, -2 if the sign is wrong;
    0 for |cmd_x| <= 0.1."""
    speed, commanded = s.base_lin_vel[:, 0].abs(), s.command[:, 0].abs()
    reward = torch.where(speed < 0.5 * commanded, -1.0, torch.where(speed > 1.2 * commanded, 0.0, 1.2))
    reward = torch.where(torch.sign(s.base_lin_vel[:, 0]) != torch.sign(s.command[:, 0]), -2.0, reward)
    return reward * (commanded > 0.1)


def track_vel_hard(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """(exp(-10 e_xy) + exp(-10 e_wz)) / 2 - 0.2 (e_xy + e_wz),
    e_xy = |cmd_xy - v_xy|, e_wz = |cmd_wz - w_z|."""
    lin_error = torch.linalg.vector_norm(s.command[:, :2] - s.base_lin_vel[:, :2], dim=1)
    ang_error = torch.abs(s.command[:, 2] - s.base_ang_vel[:, 2])
    return (torch.exp(-lin_error * 10.0) + torch.exp(-ang_error * 10.0)) / 2.0 - 0.2 * (lin_error + ang_error)


def orientation(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """(exp(-10 (|roll| + |pitch|)) + exp(-20 |g_xy|)) / 2; roll, pitch (XYZ Euler) from projected gravity."""
    gravity = s.projected_gravity
    roll = torch.atan2(-gravity[:, 1], -gravity[:, 2])
    pitch = torch.atan2(gravity[:, 0], torch.hypot(gravity[:, 1], gravity[:, 2]))
    euler = torch.exp(-(roll.abs() + pitch.abs()) * 10.0)
    tilt = torch.exp(-torch.linalg.vector_norm(gravity[:, :2], dim=1) * 20.0)
    return (euler + tilt) / 2.0


def base_height(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """exp(-100 |h - h_target|)."""
    return torch.exp(-torch.abs(s.base_height - c.base_height_target) * 100.0)


def base_acc(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """exp(-k |a|), k = base_acc_sharpness (s^2/m)."""
    return torch.exp(-torch.linalg.vector_norm(s.base_lin_acc, dim=1) * c.base_acc_sharpness)


def feet_clearance(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """sum over swing feet (not in the stance mask) of [|z_sole - z_target| < tolerance]."""
    near_target = torch.abs(s.foot_pos[..., 2] - c.feet_clearance_target) < c.feet_clearance_tolerance
    return torch.sum(near_target & ~s.stance_mask, dim=1).float()


def swing_foot_lift(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """sum over swing feet (not in the stance mask) of clamp(z_sole / z_target, 0, 1): the way up to the
    clearance target that feet_clearance pays only within its band."""
    lift = (s.foot_pos[..., 2] / c.feet_clearance_target).clamp(0.0, 1.0)
    return torch.sum(lift * ~s.stance_mask, dim=1)


def feet_contact_number(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """mean over feet of (1 if contact == stance mask else -0.3)."""
    return torch.where(s.foot_contact == s.stance_mask, 1.0, -0.3).mean(dim=1)


def feet_air_time(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """sum over feet touching down now of min(air time, air_time_max), while walking: a standing robot that
    steps in place earns nothing for it."""
    touchdowns = torch.sum(s.feet_air_time.clamp(0.0, c.feet_air_time_max) * s.first_contact, dim=1)
    return touchdowns * _walking(s)


def stand_still(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """number of feet off the ground, while standing: a robot told to stand that keeps stepping (or shuffles
    its feet long after the stop) pays for every step of it."""
    return torch.sum(~s.foot_contact, dim=1).float() * s.standing.float()


def standing_arm_speed(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """sum |qdot| (rad/s) of the arm joints, while standing: with its feet still a robot told to stand kept its
    arms swinging at the gait's rhythm (8-10 deg each way). The arms only: charged for every joint, a stop after
    walking (some 20 rad/s summed) pushed the step's total under 0, where the clip at 0 silences every term."""
    return torch.sum(s.arm_vel.abs(), dim=1) * s.standing.float()


def standing_arm_pose(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """sum |theta_arm - theta_default| (rad), while standing: the speed term alone let the arms come to rest
    wherever the last swing left them, and drift there (11-12 deg P98 - P2 in the standing trial)."""
    return torch.sum((s.arm_pos - s.arm_default_pos).abs(), dim=1) * s.standing.float()


def arm_swing_excess(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """sum max(|theta_arm - theta_default| - h, 0) (rad), h = arm_swing_half_range, while walking: keeps
    the swing inside the evaluation's 35 deg, which the Eq. 1-9 terms (arm to thigh 1.5 : 1) alone hold too
    weakly against strong velocity tracking."""
    excess = ((s.arm_pos - s.arm_default_pos).abs() - c.arm_swing_half_range).clamp(min=0.0)
    return excess.sum(dim=1) * _walking(s)


def stance_share_asymmetry(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """|share_L - share_R|, each foot's share of the last gait cycle on the ground, while walking:
    against one foot lingering on the ground longer than the other (the evaluation's gait symmetry index)."""
    return (m.cycle_stance_share[:, 0] - m.cycle_stance_share[:, 1]).abs() * m.cycle_ready * _walking(s)


def foot_slip(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """sum over feet in contact of sqrt(|v_foot_xy|)."""
    speed = torch.linalg.vector_norm(s.foot_vel[..., :2], dim=-1)
    return torch.sum(torch.sqrt(speed) * s.foot_contact, dim=1)


def feet_contact_forces(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """sum over feet of clip(F_normal - F_max, 0, 400): stomping."""
    return torch.sum((s.foot_contact_force - c.feet_max_contact_force).clamp(0.0, 400.0), dim=1)


def feet_distance(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """(exp(-100 |min(d - d_min, 0)|) + exp(-100 |max(d - d_max - t |cmd_vy|, 0)|)) / 2, d the lateral
    (heading frame) distance of the left sole from the right, clipped 0.5 m beyond the band, negative when the
    legs cross; t = distance_side_allowance: the band widens by the sideways stride the command asks for."""
    distance = _lateral_separation(s.foot_pos, s.base_quat)
    return _distance_band(distance, c.feet_min_distance, _side_step_widened(c.feet_max_distance, s, c))


def knee_distance(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """feet_distance's band on the knees."""
    distance = _lateral_separation(s.knee_pos, s.base_quat)
    return _distance_band(distance, c.knee_min_distance, _side_step_widened(c.knee_max_distance, s, c))


def joint_pos(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """exp(-2 |q - q_ref|) - 0.2 min(|q - q_ref|, 0.5): follow the gait reference."""
    error = torch.linalg.vector_norm(s.joint_pos - s.ref_joint_pos, dim=1)
    return torch.exp(-2.0 * error) - 0.2 * error.clamp(0.0, 0.5)


def default_joint_pos(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """exp(-100 max(sum_legs |dq_splay| - 0.1 - a |cmd_wz| - b |cmd_vy|, 0)) - 0.01 |dq|, dq = q - q_default,
    dq_splay a leg's hip roll and yaw, a = splay_turn_allowance, b = splay_side_allowance: keeps the legs from
    splaying or twisting, except as much as a commanded turn or sideways step needs."""
    offset = s.joint_pos - s.default_joint_pos
    splay = torch.linalg.vector_norm(offset[:, m.splay_joints], dim=-1).sum(dim=1)
    allowed = (0.1 + c.splay_turn_allowance * s.command[:, 2].abs()
               + c.splay_side_allowance * s.command[:, 1].abs())
    return torch.exp(-100.0 * (splay - allowed).clamp(0.0, 50.0)) - 0.01 * torch.linalg.vector_norm(offset, dim=1)


def action_smoothness(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """|a_t - a_t-1|^2 + |a_t - 2 a_t-1 + a_t-2|^2 + 0.05 |a_t|_1."""
    first = torch.sum(torch.square(s.actions - s.last_actions), dim=1)
    second = torch.sum(torch.square(s.actions - 2.0 * s.last_actions + s.last_last_actions), dim=1)
    return first + second + 0.05 * torch.sum(torch.abs(s.actions), dim=1)


def torques(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """|tau|^2."""
    return torch.sum(torch.square(s.joint_torque), dim=1)


def dof_vel(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """|qdot|^2."""
    return torch.sum(torch.square(s.joint_vel), dim=1)


def dof_acc(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """|qddot|^2."""
    return torch.sum(torch.square(s.joint_acc), dim=1)


def collision(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """number of non-foot geoms touching the floor."""
    return s.body_contact.float()


def dof_pos_limits(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """sum of the distance outside the soft range: the limits shrunk about their middle by a factor
    soft_position_limit."""
    lower, upper = s.position_limits[:, 0], s.position_limits[:, 1]
    middle, half_range = (lower + upper) / 2.0, (upper - lower) / 2.0 * c.soft_position_limit
    below = (middle - half_range - s.joint_pos).clamp(min=0.0)
    above = (s.joint_pos - middle - half_range).clamp(min=0.0)
    return torch.sum(below + above, dim=1)


def dof_vel_limits(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """sum of clip(|qdot| - k qdot_max, 0, 1), k = soft_velocity_limit."""
    excess = s.joint_vel.abs() - s.velocity_limits * c.soft_velocity_limit
    return torch.sum(excess.clamp(0.0, 1.0), dim=1)


def torque_limits(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """sum of max(|tau| - k tau_max, 0), k = soft_torque_limit."""
    return torch.sum((s.joint_torque.abs() - s.effort_limits * c.soft_torque_limit).clamp(min=0.0), dim=1)


# ---------------------------------------------------------------- the paper's Eq. 1-9
# Every one is multiplied by the walking mask: a standing command asks for no swing at all.

def active(v: torch.Tensor, c: RewardParameters) -> torch.Tensor:
    """Eq. 1: Active(v) = sigmoid(alpha_1 (v - v_min)) (1 - sigmoid(beta_1 (v - v_max)))."""
    return (torch.sigmoid(c.arm_speed_rise * (v - c.arm_speed_min))
            * (1.0 - torch.sigmoid(c.arm_speed_fall * (v - c.arm_speed_max))))


def _arm_swing_reward(speed: torch.Tensor, s: RewardState, m: ManagerSignals,
                      c: RewardParameters) -> torch.Tensor:
    """Eq. 2 averaged over the arms: Active(v) (1 - C |v - v_opt|) + gamma xi."""
    closeness = 1.0 - c.arm_speed_penalty * torch.abs(speed - c.arm_speed_opt)
    quality = torch.mean(active(speed, c) * closeness, dim=1)
    return (quality + c.perturbation_gamma * m.xi) * _walking(s)


def arm_swing_speed_literal(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """Eq. 1-2 with v_arm = |v_hand| now."""
    return _arm_swing_reward(torch.linalg.vector_norm(s.hand_vel, dim=-1), s, m, c)


def arm_swing_speed_intent(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """Eq. 1-2 with v_arm = the RMS hand speed over the last gait cycle: a swing's speed, not its phase."""
    return _arm_swing_reward(m.hand_speed_rms, s, m, c)


def arm_speed_asymmetry_literal(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """Eq. 3 (weight -lambda_1): |v_L - v_R|."""
    return torch.linalg.vector_norm(s.hand_vel[:, 0] - s.hand_vel[:, 1], dim=-1) * _walking(s)


def arm_speed_asymmetry_intent(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """Eq. 3 (weight -lambda_1): (|v_L - M v_R^-| + |v_R - M v_L^-|) / 2, ^- half a gait cycle ago, M the
    sagittal mirror: each arm does what the other did half a cycle before."""
    mirror = s.hand_vel.new_tensor(_SAGITTAL_MIRROR)
    then = m.hand_vel_half_cycle_ago * mirror
    difference = (torch.linalg.vector_norm(s.hand_vel[:, 0] - then[:, 1], dim=-1)
                  + torch.linalg.vector_norm(s.hand_vel[:, 1] - then[:, 0], dim=-1)) / 2.0
    return difference * m.history_ready * _walking(s)


def arm_position_asymmetry_literal(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """Eq. 4 (weight -lambda_2): |theta_L,arm - theta_R,arm|."""
    return torch.abs(s.arm_pos[:, 0] - s.arm_pos[:, 1]) * _walking(s)


def arm_position_asymmetry_intent(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """Eq. 4 (weight -lambda_2): the half-cycle comparison of arm angles about their defaults."""
    return _half_cycle_asymmetry(s.arm_pos, m.arm_pos_half_cycle_ago, s.arm_default_pos, s, m)


def arm_same_direction_literal(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """Eq. 5 (weight -lambda_3): |v_L + v_R|."""
    return torch.linalg.vector_norm(s.hand_vel.sum(dim=1), dim=-1) * _walking(s)


def arm_same_direction_intent(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """Eq. 5 (weight -lambda_3): |(v_L + v_R)_xy|; the hands' vertical velocities agree in a counter-swing."""
    return torch.linalg.vector_norm(s.hand_vel[..., :2].sum(dim=1), dim=-1) * _walking(s)


def thigh_asymmetry_literal(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """Eq. 6 (weight -lambda_4): |theta_L,leg - theta_R,leg|."""
    return torch.abs(s.thigh_pos[:, 0] - s.thigh_pos[:, 1]) * _walking(s)


def thigh_asymmetry_intent(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """Eq. 6 (weight -lambda_4): the half-cycle comparison of thigh angles about their defaults."""
    return _half_cycle_asymmetry(s.thigh_pos, m.thigh_pos_half_cycle_ago, s.thigh_default_pos, s, m)


def arm_counter_swing_literal(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """Eq. 7 (weight lambda_5): v_L . (-v_R)."""
    return -torch.sum(s.hand_vel[:, 0] * s.hand_vel[:, 1], dim=-1) * _walking(s)


def arm_counter_swing_intent(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """Eq. 7 (weight lambda_5): v_L . (-v_R) / (|v_L| |v_R| + eps) in the horizontal plane: the direction
    only, in [-1, 1] and near 0 for still hands, so it cannot be farmed by swinging ever faster."""
    left, right = s.hand_vel[:, 0, :2], s.hand_vel[:, 1, :2]
    scale = torch.linalg.vector_norm(left, dim=-1) * torch.linalg.vector_norm(right, dim=-1)
    return -torch.sum(left * right, dim=-1) / (scale + c.counter_swing_softening) * _walking(s)


def arm_thigh_angle_mismatch_literal(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """Eq. 8 (weight lambda_6): |theta_L,arm - alpha_2 theta_R,leg| + |theta_R,arm - alpha_3 theta_L,leg|."""
    return _cross_mismatch(s.arm_pos, s.thigh_pos, c) * _walking(s)


def arm_thigh_angle_mismatch_intent(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """Eq. 8 (weight lambda_6 < 0) on the angles less their defaults: the default pose matches."""
    return _cross_mismatch(s.arm_pos - s.arm_default_pos, s.thigh_pos - s.thigh_default_pos, c) * _walking(s)


def arm_thigh_velocity_agreement_literal(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """Eq. 9 (weight lambda_7): omega_L,arm beta_2 omega_R,leg + omega_R,arm beta_3 omega_L,leg."""
    return _cross_products(s, c).sum(dim=1) * _walking(s)


def arm_thigh_velocity_agreement_intent(s: RewardState, m: ManagerSignals, c: RewardParameters) -> torch.Tensor:
    """Eq. 9 (weight lambda_7) with each product p mapped to p / (|p| + eps): the direction agreement the
    equation names, bounded in [-2, 2] instead of growing with the square of the swing speed."""
    products = _cross_products(s, c)
    return torch.sum(products / (products.abs() + c.velocity_agreement_softening), dim=1) * _walking(s)


def _walking(s: RewardState) -> torch.Tensor:
    return (~s.standing).float()


def _half_cycle_asymmetry(now: torch.Tensor, half_cycle_ago: torch.Tensor, default: torch.Tensor,
                          s: RewardState, m: ManagerSignals) -> torch.Tensor:
    """(|x_L - x_R^-| + |x_R - x_L^-|) / 2 about the defaults: zero for a gait whose right side repeats
    the left half a cycle later, large for both sides swinging together."""
    now, then = now - default, half_cycle_ago - default
    difference = (torch.abs(now[:, 0] - then[:, 1]) + torch.abs(now[:, 1] - then[:, 0])) / 2.0
    return difference * m.history_ready * _walking(s)


def _cross_mismatch(arm: torch.Tensor, thigh: torch.Tensor, c: RewardParameters) -> torch.Tensor:
    return (torch.abs(arm[:, 0] - c.angle_ratio_left_arm * thigh[:, 1])
            + torch.abs(arm[:, 1] - c.angle_ratio_right_arm * thigh[:, 0]))


def _cross_products(s: RewardState, c: RewardParameters) -> torch.Tensor:
    return torch.stack((s.arm_vel[:, 0] * c.velocity_ratio_left_arm * s.thigh_vel[:, 1],
                        s.arm_vel[:, 1] * c.velocity_ratio_right_arm * s.thigh_vel[:, 0]), dim=1)


def _lateral_separation(points: torch.Tensor, base_quat: torch.Tensor) -> torch.Tensor:
    """(p_L - p_R) along the heading frame's y axis (the pelvis yaw only)."""
    w, x, y, z = base_quat.unbind(dim=-1)
    yaw = torch.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    offset = points[:, 0, :2] - points[:, 1, :2]
    return -torch.sin(yaw) * offset[:, 0] + torch.cos(yaw) * offset[:, 1]


def _side_step_widened(maximum: float, s: RewardState, c: RewardParameters) -> torch.Tensor:
    """The band's upper edge plus the stride of a commanded side-step: a fixed edge 0.08 m past the 0.2 m stance
    leaves no room for the range's 0.3 m/s, a 0.15 m stride per 0.5 s cycle."""
    return maximum + c.distance_side_allowance * s.command[:, 1].abs()


def _distance_band(distance: torch.Tensor, minimum: float, maximum: float | torch.Tensor) -> torch.Tensor:
    too_close = (distance - minimum).clamp(-0.5, 0.0)
    too_far = (distance - maximum).clamp(0.0, 0.5)
    return (torch.exp(-too_close.abs() * 100.0) + torch.exp(-too_far.abs() * 100.0)) / 2.0
