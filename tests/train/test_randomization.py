"""Each randomisation knob: drawn per environment within its range, and changing what the simulation does.

Every test turns one knob on and leaves the others at the nominal robot (NEUTRAL), so environments
differ only by that knob; all start from the same state and get the same actions.
"""

from __future__ import annotations

import math
from typing import Any

import pytest
import torch

from hiwalk.observation import DEFAULT_NOISE, ObservationSpec
from hiwalk.robot import load_robot
from hiwalk.train.config import ConfigError, RandomizationConfig, preset
from hiwalk.train.env import HiWalkEnv

ROBOT = load_robot()

# Every range collapsed onto the nominal robot: all environments simulate the same thing.
NEUTRAL: dict[str, Any] = dict(
    friction=(1.0, 1.0), link_mass_scale=(1.0, 1.0), added_base_mass=(0.0, 0.0), base_com_offset=(0.0, 0.0),
    kp_scale=(1.0, 1.0), kd_scale=(1.0, 1.0), motor_strength=(1.0, 1.0), joint_damping_scale=(1.0, 1.0),
    joint_armature_scale=(1.0, 1.0), joint_frictionloss=(0.0, 0.0), encoder_bias=(0.0, 0.0),
    action_latency_physics_steps=(0, 0), no_load_speed_scale=(1.0, 1.0), contact_timeconst=(0.02, 0.02),
    contact_dampratio=(1.0, 1.0), torsional_friction=(0.005, 0.005), push_lin_vel=0.0, push_ang_vel=0.0,
    init_joint_pos=0.0, init_joint_vel=0.0,
    init_base_lin_vel=0.0, init_base_ang_vel=0.0, init_base_yaw=0.0,
)


def make_env(num_envs: int = 4, *, seed: int = 0, randomization: dict[str, Any] | None = None,
             observation: ObservationSpec | None = None, **env: Any) -> HiWalkEnv:
    cfg = preset("default")
    cfg.env.num_envs = num_envs
    cfg.env.num_threads = 1
    for key, value in env.items():
        setattr(cfg.env, key, value)
    cfg.randomization = RandomizationConfig(**{**NEUTRAL, **(randomization or {})})
    cfg.observation = observation or ObservationSpec(layout="lean", noise={})
    return HiWalkEnv(cfg, ROBOT, seed=seed)


def policy_joint(name: str) -> int:
    return ROBOT.policy_joint_names.index(name)


def joint_positions(env: HiWalkEnv) -> torch.Tensor:
    """True positions of the policy joints (N, 14), action order."""
    return env.backend.read("qpos")[:, 7 + torch.as_tensor(ROBOT.policy_to_model)]



ARM = policy_joint("l_shoulder_pitch")
SCALAR_KNOBS = {
    "friction": (0.1, 1.5), "added_mass": (-0.4, 1.5), "kp_scale": (0.5, 1.5), "kd_scale": (0.5, 1.5),
    "motor_strength": (0.5, 1.5), "joint_damping_scale": (0.5, 1.5), "joint_armature_scale": (0.5, 1.5),
    "joint_frictionloss": (0.0, 0.2),
}
CONFIG_NAME = {"added_mass": "added_base_mass"}


def spearman_sign(x: torch.Tensor, y: torch.Tensor) -> int:
    """+1 if y strictly increases with x, -1 if it strictly decreases, 0 otherwise."""
    ys = y[torch.argsort(x)]
    steps = torch.sign(ys[1:] - ys[:-1])
    return int(steps[0]) if torch.all(steps == steps[0]) else 0


def test_neutral_environments_are_identical() -> None:
    env = make_env(3)
    actions = torch.randn(3, 14, generator=torch.Generator().manual_seed(0)).clamp(-1, 1)
    actions[:] = actions[0]
    for _ in range(10):
        env.step(actions)
    state = torch.cat([env.backend.read("qpos"), env.backend.read("qvel")], dim=1)
    assert torch.equal(state[0], state[1]) and torch.equal(state[0], state[2])


@pytest.mark.parametrize("knob", list(SCALAR_KNOBS))
def test_draws_are_per_env_and_within_range(knob: str) -> None:
    low, high = SCALAR_KNOBS[knob]
    env = make_env(8, randomization={CONFIG_NAME.get(knob, knob): (low, high)})
    values = getattr(env.randomizer, knob)
    assert torch.all((values >= low) & (values <= high))
    assert values.unique().numel() == values.numel()   # per env (and per motor model where drawn so)


def test_draws_reach_the_model_fields_of_each_simulation() -> None:
    knobs = {"friction": (0.2, 1.2), "kp_scale": (0.5, 1.5), "kd_scale": (0.5, 1.5), "motor_strength": (0.5, 1.5),
             "joint_damping_scale": (0.5, 1.5), "joint_armature_scale": (0.5, 1.5), "joint_frictionloss": (0.0, 0.1)}
    env = make_env(4, randomization=knobs)
    r, model, field = env.randomizer, env.backend.model, env.backend.model_field
    dofs = [model.jnt_dofadr[model.joint(j).id] for j in ROBOT.joint_names]
    close = dict(rtol=1e-5, atol=1e-7)
    torch.testing.assert_close(field("geom_friction")[:, model.geom("floor").id, 0], r.friction, **close)
    kp = torch.tensor(ROBOT.array("kp")[None] * r.kp_scale[:, None].numpy(), dtype=torch.float32)
    torch.testing.assert_close(field("actuator_gainprm")[:, :, 0], kp, **close)
    torch.testing.assert_close(field("actuator_biasprm")[:, :, 1], -kp, **close)
    kd = torch.tensor(ROBOT.array("kd")[None] * r.kd_scale[:, None].numpy(), dtype=torch.float32)
    torch.testing.assert_close(field("actuator_biasprm")[:, :, 2], -kd, **close)
    effort = torch.tensor(ROBOT.array("effort_limit")[None] * r.motor_strength[:, None].numpy(), dtype=torch.float32)
    torch.testing.assert_close(field("actuator_forcerange")[:, :, 1], effort, **close)
    damping = torch.tensor([j.motor.model.damping for j in ROBOT.joints]) * r.joint_damping_scale[:, None]
    torch.testing.assert_close(field("dof_damping")[:, dofs], damping, **close)
    # one armature draw per motor model: every joint behind a model gets that model's draw
    models = sorted(ROBOT.motor_models)
    joint_model = [models.index(j.motor.model.name) for j in ROBOT.joints]
    armature = torch.tensor([j.motor.model.armature for j in ROBOT.joints]) * r.joint_armature_scale[:, joint_model]
    torch.testing.assert_close(field("dof_armature")[:, dofs], armature, **close)
    assert len(set(joint_model)) == 3 and r.joint_armature_scale.shape == (4, 3)
    torch.testing.assert_close(field("dof_frictionloss")[:, dofs], r.joint_frictionloss[:, None].expand(-1, 23),
                               **close)


def test_low_friction_slides_further() -> None:
    env = make_env(4, randomization={"friction": (0.05, 0.5)})
    kick = torch.zeros(4, env.backend.model.nv, dtype=torch.float64)
    kick[:, 1] = 1.0   # sideways, every environment alike
    env.backend.add_qvel(torch.arange(4), kick)
    start = env.backend.read("site_xpos")[:, 0].clone()
    for _ in range(25):
        env.step(torch.zeros(4, 14))
    slide = torch.linalg.vector_norm(env.backend.read("site_xpos")[:, 0] - start, dim=-1)
    friction = env.randomizer.friction
    assert slide[friction.argmin()] > 1.5 * slide[friction.argmax()]
    assert spearman_sign(friction, slide) == -1


def test_link_and_added_masses_change_the_weight_on_the_feet() -> None:
    env = make_env(4, randomization={"link_mass_scale": (0.7, 1.3), "added_base_mass": (0.0, 2.0)})
    mass = env.backend.model_field("body_mass").sum(dim=1)
    assert mass.max() - mass.min() > 0.05 * mass.mean()
    forces = []
    for _ in range(40):
        env.step(torch.zeros(4, 14))
        forces.append(env.backend.read("cfrc_ext")[:, :, 5].sum(dim=1))
    weight = torch.stack(forces[20:]).mean(dim=0)
    torch.testing.assert_close(weight, mass * 9.81, rtol=0.03, atol=0.0)


def test_base_com_offset_moves_the_centre_of_mass() -> None:
    env = make_env(4, randomization={"base_com_offset": (-0.05, 0.05)})
    offset = env.randomizer.com_offset
    assert torch.all(offset.abs() <= 0.05) and offset.unique().numel() == 12
    base = env.backend.model.body(ROBOT.links.base).id
    share = float(env.backend.model.body_mass[base] / env.backend.model.body_mass.sum())
    com = env.backend.read("subtree_com")[:, base]
    # same pose everywhere: the whole-body centre of mass moves by the base's share of its CoM offset
    torch.testing.assert_close(com - com[0], (offset - offset[0]) * share, atol=1e-6, rtol=0.0)


@pytest.mark.parametrize(("knob", "bounds", "sign"), [
    ("kp_scale", (0.3, 2.0), +1), ("kd_scale", (0.2, 5.0), -1), ("motor_strength", (0.02, 0.2), +1),
    ("joint_damping_scale", (0.5, 30.0), -1), ("joint_armature_scale", (1.0, 20.0), -1),
    ("joint_frictionloss", (0.0, 1.0), -1),
])
def test_motor_and_joint_knobs_change_how_fast_a_joint_follows_its_target(knob: str, bounds: tuple, sign: int) -> None:
    env = make_env(5, randomization={knob: bounds})
    start = joint_positions(env)[:, ARM].clone()
    actions = torch.zeros(5, 14)
    actions[:, ARM] = 2.0   # a 0.5 rad step of the shoulder target
    for _ in range(2):
        env.step(actions)
    moved = joint_positions(env)[:, ARM] - start
    assert torch.all(moved > 0.005)
    drawn = getattr(env.randomizer, knob)
    if knob == "joint_armature_scale":   # drawn per motor model: the shoulder's
        drawn = drawn[:, sorted(ROBOT.motor_models).index(ROBOT.joints[ROBOT.joint_names.index(
            "l_shoulder_pitch")].motor.model.name)]
    assert spearman_sign(drawn, moved) == sign


def test_encoder_bias_offsets_what_the_policy_sees_and_where_the_motors_hold() -> None:
    env = make_env(4, randomization={"encoder_bias": (-0.1, 0.1)})
    bias = env.randomizer.encoder_bias[:, torch.as_tensor(ROBOT.policy_to_model)]
    assert torch.all(bias.abs() <= 0.1) and bias.unique().numel() == 4 * 14
    for _ in range(50):
        obs, *_ = env.step(torch.zeros(4, 14))
    seen, true = obs["policy"][:, 19:33], obs["critic"][:, 19:33]   # joint_vel: no bias
    torch.testing.assert_close(seen, true)
    seen, true = obs["policy"][:, 5:19], obs["critic"][:, 5:19]     # joint_pos: q + bias - default
    torch.testing.assert_close(seen - true, bias, atol=1e-6, rtol=0.0)
    # a motor holding "default" by its biased encoder holds default - bias; the waist turns about the vertical,
    # so gravity adds nothing to that
    waist = ROBOT.joint_names.index("waist_yaw")
    held = env.backend.read("qpos")[:, 7 + waist] - ROBOT.joints[waist].default_position
    waist_bias = env.randomizer.encoder_bias[:, waist]
    assert waist_bias.max() - waist_bias.min() > 0.05
    torch.testing.assert_close(held, -waist_bias, atol=0.01, rtol=0.0)


def test_action_latency_delays_the_motors_by_whole_physics_steps() -> None:
    env = make_env(15, randomization={"action_latency_physics_steps": (0, 4)})
    latency = env.randomizer.latency
    assert set(latency.tolist()) == {0, 1, 2, 3, 4}
    arm = env.backend.model.actuator("l_shoulder_pitch").id
    held = env.backend.read("actuator_force")[:, arm].clone()
    actions = torch.zeros(15, 14)
    actions[:, ARM] = 10.0
    first_change = torch.full((15,), -1)
    env.step(actions)   # sets the targets, then runs 4 physics steps; the fifth below
    # actuator_force is the last physics step's: replay the targets' arrival step by step on a twin batch
    twin = make_env(15, randomization={"action_latency_physics_steps": (0, 4)})
    twin.randomizer.latency[:] = latency
    twin.randomizer._write_model(torch.arange(15))
    target = torch.as_tensor(ROBOT.array("default_position"), dtype=torch.float32).expand(15, -1).clone()
    target[:, ROBOT.joint_names.index("l_shoulder_pitch")] += 2.5
    twin.backend.set_ctrl(target[:, twin._index.actuator_joint])
    for step in range(6):
        twin.backend.step(1)
        changed = (twin.backend.read("actuator_force")[:, arm] - held).abs() > 1.0
        first_change[changed & (first_change < 0)] = step
    assert torch.equal(first_change, latency)
    # in the env, the later the target arrives within the policy step, the less the arm has moved by its end
    moved = (joint_positions(env)[:, ARM] - ROBOT.joints[ROBOT.joint_names.index("l_shoulder_pitch")]
             .default_position).abs()
    by_latency = torch.stack([moved[latency == k].mean() for k in range(5)])
    assert torch.all(by_latency[1:] < by_latency[:-1])


def test_a_stiffer_contact_lowers_floor_penetration() -> None:
    env = make_env(5, randomization={"contact_timeconst": (0.01, 0.05)})
    for _ in range(50):
        env.step(torch.zeros(5, 14))
    sole_height = env.backend.read("site_xpos", env._index.sites[:2])[:, :, 2].mean(1)
    assert torch.all(sole_height < 0.0)   # the soles sit in the floor: soft contact
    timeconst = env.randomizer.contact_solref[:, 0]
    assert spearman_sign(timeconst, -sole_height) == +1
    solref = env.backend.model_field("geom_solref")
    torch.testing.assert_close(solref[:, env.backend.model.geom("floor").id], env.randomizer.contact_solref)


def test_torsional_friction_resists_the_feet_turning_on_the_floor() -> None:
    env = make_env(4, randomization={"torsional_friction": (0.0, 0.3)})
    model = env.backend.model
    feet = [g for g in range(model.ngeom)  # the colliding ones: the shapes drawn for a viewer touch nothing
            if model.geom_bodyid[g] in {model.body(b).id for b in ROBOT.links.feet} and model.geom_contype[g]]
    assert feet
    assert all(env.backend.model.geom_condim[g] == 4 for g in feet)
    for _ in range(10):
        env.step(torch.zeros(4, 14))
    start_yaw = 2 * torch.atan2(env.backend.read("qpos")[:, 6], env.backend.read("qpos")[:, 3])
    spin = torch.zeros(4, env.backend.model.nv, dtype=torch.float64)
    spin[:, 5] = 3.0   # rad/s about the vertical
    env.backend.add_qvel(torch.arange(4), spin)
    for _ in range(10):
        env.step(torch.zeros(4, 14))
    turned = (2 * torch.atan2(env.backend.read("qpos")[:, 6], env.backend.read("qpos")[:, 3]) - start_yaw).abs()
    assert spearman_sign(env.randomizer.torsional_friction, turned) == -1


def test_the_torque_speed_envelope_caps_torque_at_speed() -> None:
    """The shoulder's 4538 motor: 17 Nm peak, 44 rad/s no-load. Spinning forward at 22 rad/s with its target far
    ahead, it may give 17 (1 - 22/44) = 8.5 Nm along the motion; braking it keeps its whole 17 Nm."""
    env = make_env(3, randomization={"no_load_speed_scale": (1.0, 1.0)})
    model = env.backend.model
    arm = model.actuator("l_shoulder_pitch").id
    joint = ROBOT.joints[ROBOT.joint_names.index("l_shoulder_pitch")]
    assert (joint.motor.model.torque_limit, joint.motor.model.velocity_limit, joint.effort_limit) == (17, 44, 17)
    dof = int(model.jnt_dofadr[model.joint("l_shoulder_pitch").id])
    kick = torch.zeros(3, model.nv, dtype=torch.float64)
    kick[:, dof] = torch.tensor([22.0, -22.0, 0.0], dtype=torch.float64)
    env.backend.add_qvel(torch.arange(3), kick)
    target = torch.as_tensor(ROBOT.array("default_position"), dtype=torch.float32).expand(3, -1).clone()
    target[:, ROBOT.joint_names.index("l_shoulder_pitch")] += 2.5   # far ahead of the forward spin
    env.backend.set_ctrl(target[:, env._index.actuator_joint])
    speed = env.backend.read("qvel")[:, dof]
    env.randomizer.limit_torques()
    env.backend.step(1)
    force = env.backend.read("actuator_force")[:, arm]
    envelope = 17.0 * (1.0 - speed[0] / 44.0)
    torch.testing.assert_close(force[0], envelope, atol=1e-3, rtol=0.0)     # driving at speed: capped
    torch.testing.assert_close(force[1], torch.tensor(17.0), atol=1e-3, rtol=0.0)  # braking: the whole limit
    torch.testing.assert_close(force[2], torch.tensor(17.0), atol=1e-3, rtol=0.0)  # at rest: the whole limit
    # a policy step sets the envelope from the speeds it starts with
    stepped = make_env(1, randomization={"no_load_speed_scale": (1.0, 1.0)})
    stepped.backend.add_qvel(torch.arange(1), kick[:1])
    start_speed = float(stepped.backend.read("qvel")[0, dof])
    stepped.step(torch.zeros(1, 14))
    upper = stepped.backend.model_field("actuator_forcerange")[0, arm, 1]
    torch.testing.assert_close(upper, torch.tensor(17.0 * (1.0 - start_speed / 44.0)), atol=1e-3, rtol=0.0)
    # the same spin on the nominal robot (randomisation off) gets the constant limit
    nominal = make_env(1, randomization={"enabled": False})
    nominal.backend.add_qvel(torch.arange(1), kick[:1])
    nominal.backend.set_ctrl(target[:1, nominal._index.actuator_joint])
    nominal.step(torch.full((1, 14), 0.0).index_fill_(1, torch.tensor([ARM]), 10.0))
    torch.testing.assert_close(nominal.backend.model_field("actuator_forcerange"),
                               torch.as_tensor(model.actuator_forcerange, dtype=torch.float32)[None])


def test_pushes_kick_the_base_on_their_interval() -> None:
    push = {"push_interval_s": 0.1, "push_lin_vel": 0.3, "push_ang_vel": 0.3}
    pushed, still = make_env(4, randomization=push), make_env(4)
    pushes = torch.zeros(4, dtype=torch.long)
    for step in range(25):
        before = pushed.randomizer.push_lin_vel.clone()
        _, _, dones, _ = pushed.step(torch.zeros(4, 14))
        still.step(torch.zeros(4, 14))
        assert not dones.any()
        kicked = torch.any(pushed.randomizer.push_lin_vel != before, dim=1)
        pushes += kicked
        if step < 4 and kicked.any() and not (pushes > 1).any():
            # the first kicks land on identical twins: the velocity difference is exactly the kick
            diff = pushed.backend.read("qvel") - still.backend.read("qvel")
            ids = kicked.nonzero().squeeze(-1)
            torch.testing.assert_close(diff[ids, 0:2], pushed.randomizer.push_lin_vel[ids], atol=1e-5, rtol=0)
            torch.testing.assert_close(diff[ids, 3:6], pushed.randomizer.push_ang_vel[ids], atol=1e-5, rtol=0)
    assert torch.all(pushed.randomizer.push_lin_vel.abs() <= 0.3)
    assert torch.all(pushed.randomizer.push_ang_vel.abs() <= 0.3)
    assert torch.all(pushes == 5)    # 25 steps of 0.02 s, one push per 0.1 s


def test_initial_state_is_perturbed_within_range() -> None:
    noise = {"init_joint_pos": 0.2, "init_joint_vel": 0.5, "init_base_lin_vel": 0.3, "init_base_ang_vel": 0.4,
             "init_base_yaw": math.pi}
    env = make_env(6, randomization=noise)
    qpos, qvel = env.backend.read("qpos"), env.backend.read("qvel")
    offset = qpos[:, 7:] - torch.as_tensor(env.backend.model.key("default").qpos[7:], dtype=torch.float32)
    limits = torch.as_tensor([j.position_limits for j in ROBOT.joints], dtype=torch.float32)
    assert torch.all(offset.abs() <= 0.2 + 1e-6) and offset.abs().max() > 0.1
    assert torch.all((qpos[:, 7:] >= limits[:, 0] - 1e-6) & (qpos[:, 7:] <= limits[:, 1] + 1e-6))
    assert torch.all(qvel[:, 0:3].abs() <= 0.3) and torch.all(qvel[:, 3:6].abs() <= 0.4)
    assert torch.all(qvel[:, 6:].abs() <= 0.5)
    yaw = 2 * torch.atan2(qpos[:, 6], qpos[:, 3])
    assert yaw.unique().numel() == 6 and torch.all(yaw.abs() <= math.pi)
    assert torch.all(qpos[:, 4:6] == 0)   # heading only: the robot starts upright


def test_observation_noise_stays_within_its_amplitude() -> None:
    spec = ObservationSpec(layout="lean", noise=dict(DEFAULT_NOISE))
    env = make_env(4, observation=spec)
    obs, *_ = env.step(torch.zeros(4, 14))
    noise = obs["policy"] - obs["critic"][:, :53]
    amplitude = torch.tensor(spec.noise_vector())
    assert torch.all(noise.abs() <= amplitude + 1e-6)
    assert torch.all((noise.abs() > 0) == (amplitude > 0))
    assert not torch.equal(noise[0], noise[1])


def test_disabled_randomization_is_the_nominal_robot() -> None:
    env = make_env(3, randomization={"enabled": False, "friction": (0.1, 2.0), "kp_scale": (0.1, 3.0)},
                   observation=ObservationSpec(layout="lean"))
    model = env.backend.model
    obs, *_ = env.step(torch.zeros(3, 14))
    for name in ("geom_friction", "actuator_gainprm", "body_mass", "geom_solref", "actuator_forcerange",
                 "dof_armature"):
        torch.testing.assert_close(env.backend.model_field(name), torch.as_tensor(getattr(model, name)).float()
                                   .expand(3, *getattr(model, name).shape))
    # hi.xml as it is: no torsional friction (condim 3), no control history (no delay)
    assert set(model.geom_condim.tolist()) == {3} and model.nhistory == 0
    torch.testing.assert_close(obs["policy"], obs["critic"][:, :53])


def test_only_reset_environments_get_new_draws() -> None:
    env = make_env(4, randomization={"friction": (0.1, 1.5)})
    before = env.randomizer.friction.clone()
    env.randomizer.randomize(torch.tensor([2]))
    after = env.randomizer.friction
    assert after[2] != before[2]
    torch.testing.assert_close(after[[0, 1, 3]], before[[0, 1, 3]])
    floor = env.backend.model.geom("floor").id
    torch.testing.assert_close(env.backend.model_field("geom_friction")[:, floor, 0], after)


def test_a_mass_range_that_empties_the_base_is_refused() -> None:
    with pytest.raises(ConfigError, match=r"^randomization\.added_base_mass: -5\.0 kg would leave the base link"):
        make_env(2, randomization={"added_base_mass": (-5.0, 0.0)})


def test_the_push_curriculum_raises_the_level_of_survivors_and_lowers_that_of_fallers() -> None:
    env = make_env(4, randomization={"push_lin_vel": 1.0, "push_start_level": 0.4, "push_level_step": 0.25})
    randomizer, everyone = env.randomizer, torch.arange(4)
    torch.testing.assert_close(randomizer.push_level, torch.full((4,), 0.4))
    fallen = torch.tensor([False, False, True, True])
    randomizer.update_push_level(everyone, fallen)
    torch.testing.assert_close(randomizer.push_level, torch.tensor([0.65, 0.65, 0.4, 0.4]))
    for _ in range(3):
        randomizer.update_push_level(everyone[:1], torch.tensor([False]))
    randomizer.update_push_level(everyone[1:2], torch.tensor([True]))
    torch.testing.assert_close(randomizer.push_level, torch.tensor([1.0, 0.4, 0.4, 0.4]))


def test_pushes_reach_only_as_far_as_each_environments_level() -> None:
    push = {"push_interval_s": 0.02, "push_lin_vel": 1.0, "push_start_level": 0.2, "push_level_step": 0.8}
    env = make_env(64, randomization=push)
    env.randomizer.update_push_level(torch.arange(32), torch.zeros(32, dtype=torch.bool))  # half at level 1.0
    largest = torch.zeros(64)
    for _ in range(10):
        env.randomizer.push()
        largest = torch.maximum(largest, env.randomizer.push_lin_vel.abs().amax(dim=1))
    assert torch.all(largest[32:] <= 0.2) and torch.all(largest[32:] > 0.1)
    assert torch.all(largest[:32] <= 1.0) and largest[:32].max() > 0.8


def test_the_env_raises_the_push_level_when_an_episode_reaches_its_time_limit() -> None:
    env = make_env(2, randomization={"push_start_level": 0.5, "push_level_step": 0.1}, episode_length_s=0.1)
    for _ in range(5):
        env.step(torch.zeros(2, 14))
    torch.testing.assert_close(env.randomizer.push_level, torch.full((2,), 0.6))


def test_push_levels_come_back_from_their_saved_state_and_fit_another_env_count() -> None:
    curriculum = {"push_lin_vel": 1.0, "push_start_level": 0.4, "push_level_step": 0.3}
    trained = make_env(3, randomization=curriculum)
    trained.randomizer.update_push_level(torch.arange(2), torch.zeros(2, dtype=torch.bool))
    state = trained.curriculum_state()
    torch.testing.assert_close(state["push_level"], torch.tensor([0.7, 0.7, 0.4]))
    resumed = make_env(3, randomization=curriculum)
    resumed.load_curriculum_state(state)
    torch.testing.assert_close(resumed.randomizer.push_level, torch.tensor([0.7, 0.7, 0.4]))
    more = make_env(5, randomization={**curriculum, "push_start_level": 0.5})  # a config edited on resume
    more.load_curriculum_state(state)
    torch.testing.assert_close(more.randomizer.push_level, torch.tensor([0.7, 0.7, 0.5, 0.7, 0.7]))
