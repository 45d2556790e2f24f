"""Domain randomisation: each environment's own robot, floor, motors, delays, pushes and initial state.

Physical parameters are drawn per environment at every reset and written into that simulation's own model
fields through the backend (no MjModel per environment); mj_setConst follows where MuJoCo derives constants from
them. Two things the real Hi does and hi.xml does not are switched on in the model itself (`simulation_model`):
torsional friction at the feet (condim 4) and a control history, so that MuJoCo's actuator delay holds each
target back a drawn number of physics steps. The motors' torque falls with their speed toward the no-load speed:
`limit_torques` narrows each actuator's force range to that envelope at the start of every policy step (it lags
the speed by at most one policy step; refreshing it before each physics step cost 35-40 % of the env's
throughput, docs/training.md). Pushes kick the base velocity on a per-environment timer. The draws stay available
for the critic.
"""

from __future__ import annotations

import mujoco
import torch

from hiwalk.robot import Robot
from hiwalk.terrain.layout import TerrainMap
from hiwalk.terrain.mjcf import terrain_model_spec
from hiwalk.train.backend import PhysicsBackend
from hiwalk.train.config import ConfigError, RandomizationConfig
from hiwalk.train.identified import apply_identified

FREE_JOINT_DOFS = 6
TORSIONAL_CONDIM = 4   # MuJoCo's contact dimension with torsional friction


def foot_geoms(model: mujoco.MjModel, robot: Robot) -> list[int]:
    """The colliding geoms of robot.yaml's foot links: where torsional friction acts."""
    feet = {model.body(name).id for name in robot.links.feet}
    return [g for g in range(model.ngeom) if model.geom_bodyid[g] in feet
            and (model.geom_contype[g] or model.geom_conaffinity[g])]


def simulation_model(robot: Robot, cfg: RandomizationConfig, physics_timestep: float,
                     terrain: TerrainMap | None = None) -> mujoco.MjModel:
    """hi.xml at `physics_timestep`, its floor the terrain's heightfield when there is one; when randomising,
    with torsional friction at the feet and room in each actuator's control history for the longest drawn
    latency (MuJoCo compiles that buffer's size in)."""
    if not cfg.enabled and terrain is None:
        model = mujoco.MjModel.from_xml_path(str(robot.mjcf_path))
    elif not cfg.enabled:
        model = terrain_model_spec(str(robot.mjcf_path), terrain).compile()
    else:
        spec = terrain_model_spec(str(robot.mjcf_path), terrain)
        samples = cfg.action_latency_physics_steps[1] + 1 if cfg.action_latency_physics_steps[1] else 0
        for actuator in spec.actuators:
            actuator.nsample = samples
        model = spec.compile()
        model.geom_condim[foot_geoms(model, robot)] = TORSIONAL_CONDIM
    model.opt.timestep = physics_timestep
    apply_identified(model, robot, cfg.identified)
    return model


class DomainRandomizer:
    def __init__(self, cfg: RandomizationConfig, robot: Robot, backend: PhysicsBackend, policy_dt: float,
                 generator: torch.Generator) -> None:
        self.cfg = cfg
        self.enabled = cfg.enabled
        self._backend = backend
        self._generator = generator
        model = backend.model
        n, device = backend.num_envs, backend.device
        self._device = device
        self._base = model.body(robot.links.base).id
        self._collision_geoms = torch.tensor(
            [g for g in range(model.ngeom) if model.geom_contype[g] or model.geom_conaffinity[g]], device=device)
        self._foot_geoms = torch.tensor(foot_geoms(model, robot), device=device)
        self._timestep = float(model.opt.timestep)
        self._joint_dofs = torch.tensor([model.jnt_dofadr[model.joint(j).id] for j in robot.joint_names],
                                        device=device)
        self._joint_qpos = torch.tensor([model.jnt_qposadr[model.joint(j).id] for j in robot.joint_names],
                                        device=device)
        self._joint_limits = torch.tensor(model.jnt_range[[model.joint(j).id for j in robot.joint_names]],
                                          dtype=torch.float64, device=device)
        self._default_qpos = torch.tensor(model.key("default").qpos, dtype=torch.float64, device=device)
        self._nominal = {name: backend.model_field(name)[0].double() for name in (
            "geom_friction", "body_mass", "body_inertia", "body_ipos", "actuator_gainprm", "actuator_biasprm",
            "actuator_forcerange", "dof_damping", "dof_armature", "dof_frictionloss", "geom_solref")}
        self._motors = _MotorTable(model, robot, device)
        self._everyone = torch.arange(n, device=device)
        lightest_base = self._nominal["body_mass"][self._base] * cfg.link_mass_scale[0] + cfg.added_base_mass[0]
        if cfg.enabled and lightest_base <= 0:
            raise ConfigError(f"randomization.added_base_mass: {cfg.added_base_mass[0]} kg would leave the base "
                              f"link {robot.links.base} ({float(self._nominal['body_mass'][self._base]):.3f} kg) "
                              "with no mass")
        self._push_interval = max(1, round(cfg.push_interval_s / policy_dt))

        def ones(*shape: int) -> torch.Tensor:
            return torch.ones(n, *shape, device=device)

        # the current draws; the nominal robot until the first reset
        self.friction = ones() * float(self._nominal["geom_friction"][self._collision_geoms[0], 0])
        self.link_mass_scale = ones(model.nbody)
        self.added_mass = torch.zeros(n, device=device)
        self.com_offset = torch.zeros(n, 3, device=device)
        self.kp_scale, self.kd_scale, self.motor_strength = ones(), ones(), ones()
        self.joint_damping_scale = ones()
        self.joint_armature_scale = ones(self._motors.count)     # one draw per motor model
        self.no_load_speed_scale = ones(self._motors.count)      # one draw per motor model
        self.joint_frictionloss = torch.zeros(n, device=device)
        self.encoder_bias = torch.zeros(n, len(robot.joint_names), device=device)
        self.latency = torch.zeros(n, dtype=torch.long, device=device)   # physics steps
        nominal_solref = self._nominal["geom_solref"][self._collision_geoms[0]]
        self.contact_solref = nominal_solref.float().expand(n, 2).clone()    # (timeconst, dampratio)
        torsion = self._nominal["geom_friction"][self._foot_geoms[0], 1] if len(self._foot_geoms) else 0.0
        self.torsional_friction = ones() * float(torsion)
        self.push_lin_vel = torch.zeros(n, 2, device=device)
        self.push_ang_vel = torch.zeros(n, 3, device=device)
        self._steps_to_push = torch.full((n,), self._push_interval, dtype=torch.long, device=device)
        self.push_level = torch.full((n,), float(cfg.push_start_level), device=device)

    @property
    def limits_torque(self) -> bool:
        """Whether the torque limits follow the motors' speed (`limit_torques` at every policy step)."""
        return self.enabled

    def _uniform(self, bounds: tuple[float, float], *shape: int) -> torch.Tensor:
        low, high = bounds
        return low + (high - low) * torch.rand(*shape, device=self._device, generator=self._generator)

    def randomize(self, env_ids: torch.Tensor) -> None:
        """Draw new parameters for these environments and write them into their simulations."""
        if not self.enabled or env_ids.numel() == 0:
            return
        cfg, k = self.cfg, env_ids.numel()
        self.friction[env_ids] = self._uniform(cfg.friction, k)
        self.link_mass_scale[env_ids] = self._uniform(cfg.link_mass_scale, k, self.link_mass_scale.shape[1])
        self.added_mass[env_ids] = self._uniform(cfg.added_base_mass, k)
        self.com_offset[env_ids] = self._uniform(cfg.base_com_offset, k, 3)
        self.kp_scale[env_ids] = self._uniform(cfg.kp_scale, k)
        self.kd_scale[env_ids] = self._uniform(cfg.kd_scale, k)
        self.motor_strength[env_ids] = self._uniform(cfg.motor_strength, k)
        self.joint_damping_scale[env_ids] = self._uniform(cfg.joint_damping_scale, k)
        self.joint_armature_scale[env_ids] = self._uniform(cfg.joint_armature_scale, k, self._motors.count)
        self.no_load_speed_scale[env_ids] = self._uniform(cfg.no_load_speed_scale, k, self._motors.count)
        self.joint_frictionloss[env_ids] = self._uniform(cfg.joint_frictionloss, k)
        self.encoder_bias[env_ids] = self._uniform(cfg.encoder_bias, k, self.encoder_bias.shape[1])
        low, high = cfg.action_latency_physics_steps
        self.latency[env_ids] = torch.randint(low, high + 1, (k,), device=self._device, generator=self._generator)
        self.contact_solref[env_ids, 0] = self._uniform(cfg.contact_timeconst, k)
        self.contact_solref[env_ids, 1] = self._uniform(cfg.contact_dampratio, k)
        self.torsional_friction[env_ids] = self._uniform(cfg.torsional_friction, k)
        self.push_lin_vel[env_ids] = 0.0
        self.push_ang_vel[env_ids] = 0.0
        # the first push comes at a random time, so that environments are not pushed in lockstep
        self._steps_to_push[env_ids] = torch.randint(1, self._push_interval + 1, (k,), device=self._device,
                                                     generator=self._generator)
        self._write_model(env_ids)

    def _write_model(self, env_ids: torch.Tensor) -> None:
        nominal, set_field, k = self._nominal, self._backend.set_model_field, env_ids.numel()

        def per_env(name: str) -> torch.Tensor:
            return nominal[name].expand(k, *nominal[name].shape).clone()

        friction = per_env("geom_friction")
        friction[:, self._collision_geoms, 0] = self.friction[env_ids, None].double()
        friction[:, self._foot_geoms, 1] = self.torsional_friction[env_ids, None].double()
        set_field("geom_friction", env_ids, friction)
        # every colliding geom gets the same solref, so MuJoCo's mix of a contact's two geoms is that value
        solref = per_env("geom_solref")
        solref[:, self._collision_geoms] = self.contact_solref[env_ids, None].double()
        set_field("geom_solref", env_ids, solref)
        if self.cfg.action_latency_physics_steps[1]:
            delay = (self.latency[env_ids].double() * self._timestep)[:, None]
            set_field("actuator_delay", env_ids, delay.expand(k, self._motors.actuator_model.numel()))

        mass_scale = self.link_mass_scale[env_ids].double()
        mass_scale[:, 0] = 1.0  # the world body
        mass = nominal["body_mass"] * mass_scale
        base_mass = mass[:, self._base] + self.added_mass[env_ids].double()
        # the added mass keeps the base link's density: inertia grows with it
        mass_scale[:, self._base] *= base_mass / mass[:, self._base]
        mass[:, self._base] = base_mass
        set_field("body_mass", env_ids, mass)
        set_field("body_inertia", env_ids, nominal["body_inertia"] * mass_scale[:, :, None])
        ipos = per_env("body_ipos")
        ipos[:, self._base] += self.com_offset[env_ids].double()
        set_field("body_ipos", env_ids, ipos)

        kp, kd = self.kp_scale[env_ids, None].double(), self.kd_scale[env_ids, None].double()
        gain, bias = per_env("actuator_gainprm"), per_env("actuator_biasprm")
        gain[:, :, 0] *= kp
        bias[:, :, 1] *= kp
        bias[:, :, 2] *= kd
        set_field("actuator_gainprm", env_ids, gain)
        set_field("actuator_biasprm", env_ids, bias)
        strength = self.motor_strength[env_ids, None, None].double()
        set_field("actuator_forcerange", env_ids, nominal["actuator_forcerange"] * strength)

        dofs = self._joint_dofs
        damping = per_env("dof_damping")
        damping[:, dofs] *= self.joint_damping_scale[env_ids, None].double()
        set_field("dof_damping", env_ids, damping)
        armature = per_env("dof_armature")
        armature[:, dofs] *= self.joint_armature_scale[env_ids][:, self._motors.joint_model].double()
        set_field("dof_armature", env_ids, armature)
        frictionloss = per_env("dof_frictionloss")
        # added to the nominal friction loss: hi.xml's 0, or hiwalk-sysid's (randomization.identified)
        frictionloss[:, dofs] += self.joint_frictionloss[env_ids, None].double()
        set_field("dof_frictionloss", env_ids, frictionloss)
        # masses, inertias, CoM and armature feed mj_setConst's derived quantities
        self._backend.update_constants(env_ids)

    def limit_torques(self) -> None:
        """Narrow every simulation's actuator force ranges to its motors' torque-speed envelope at the current
        joint speeds: driving along its motion a motor gives at most peak * (1 - |speed| / no-load speed), and
        never more than the joint's limit; braking it gives the joint's whole limit."""
        motors = self._motors
        speed = self._backend.read("qvel")[:, motors.actuator_dof]
        strength = self.motor_strength[:, None]
        no_load = motors.no_load_speed * self.no_load_speed_scale[:, motors.actuator_model]
        envelope = (motors.peak_torque * strength * (1.0 - speed.abs() / no_load)).clamp(min=0.0)
        limit = motors.joint_limit * strength
        driving = torch.minimum(limit, envelope)
        upper = torch.where(speed > 0, driving, limit)
        lower = -torch.where(speed < 0, driving, limit)
        self._backend.set_model_field("actuator_forcerange", self._everyone, torch.stack([lower, upper], dim=-1))

    def initial_state(self, env_ids: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(qpos, qvel) to start these environments from: the default keyframe, perturbed when enabled."""
        k, cfg = env_ids.numel(), self.cfg
        qpos = self._default_qpos.expand(k, -1).clone()
        qvel = torch.zeros(k, self._backend.model.nv, dtype=torch.float64, device=self._device)
        if not self.enabled:
            return qpos, qvel
        joints = qpos[:, self._joint_qpos] + self._uniform((-cfg.init_joint_pos, cfg.init_joint_pos),
                                                            k, len(self._joint_qpos)).double()
        qpos[:, self._joint_qpos] = torch.clamp(joints, self._joint_limits[:, 0], self._joint_limits[:, 1])
        half_yaw = 0.5 * self._uniform((-cfg.init_base_yaw, cfg.init_base_yaw), k).double()
        qpos[:, 3:7] = torch.stack([half_yaw.cos(), 0 * half_yaw, 0 * half_yaw, half_yaw.sin()], dim=-1)
        qvel[:, 0:3] = self._uniform((-cfg.init_base_lin_vel, cfg.init_base_lin_vel), k, 3).double()
        qvel[:, 3:6] = self._uniform((-cfg.init_base_ang_vel, cfg.init_base_ang_vel), k, 3).double()
        qvel[:, self._joint_dofs] = self._uniform((-cfg.init_joint_vel, cfg.init_joint_vel),
                                                  k, len(self._joint_dofs)).double()
        return qpos, qvel

    def update_push_level(self, env_ids: torch.Tensor, fallen: torch.Tensor) -> None:
        """The push curriculum: an environment whose episode reached its time limit is pushed harder in the next,
        one that fell less hard, between push_start_level and 1 of push_lin_vel.

        A policy pushed at 1 m/s from the start learns to brace and stand (docs/training.md); one that first
        learns to walk under small pushes then takes large ones.
        """
        cfg = self.cfg
        change = torch.where(fallen, -cfg.push_level_step, cfg.push_level_step)
        self.push_level[env_ids] = (self.push_level[env_ids] + change).clamp(cfg.push_start_level, 1.0)

    def curriculum_state(self) -> dict[str, torch.Tensor]:
        """What the curriculum has learned of each environment, for a checkpoint: its push level."""
        return {"push_level": self.push_level.detach().cpu().clone()}

    def load_curriculum_state(self, state: dict[str, torch.Tensor]) -> None:
        """Take the push levels of `curriculum_state` back, so that a resumed run goes on from them instead of
        climbing again from push_start_level. Another environment count reuses the saved levels in turn; levels
        outside this config's [push_start_level, 1] are clamped into it."""
        saved = state["push_level"].to(self.push_level)
        n = self.push_level.numel()
        tiled = saved[torch.arange(n, device=saved.device) % saved.numel()]
        self.push_level.copy_(tiled.nan_to_num(self.cfg.push_start_level).clamp(self.cfg.push_start_level, 1.0))

    def push(self) -> torch.Tensor:
        """Advance the push timers one policy step and kick the base of the environments that are due.

        The kick adds to the base's world-frame xy velocity and body-frame angular velocity. Returns their ids.
        """
        if not self.enabled:
            return torch.zeros(0, dtype=torch.long, device=self._device)
        self._steps_to_push -= 1
        due = (self._steps_to_push <= 0).nonzero().squeeze(-1)
        k = due.numel()
        if k:
            cfg = self.cfg
            reach = cfg.push_lin_vel * self.push_level[due, None]
            self.push_lin_vel[due] = self._uniform((-1.0, 1.0), k, 2) * reach
            self.push_ang_vel[due] = self._uniform((-cfg.push_ang_vel, cfg.push_ang_vel), k, 3)
            kick = torch.zeros(k, self._backend.model.nv, dtype=torch.float64, device=self._device)
            kick[:, 0:2] = self.push_lin_vel[due].double()
            kick[:, 3:FREE_JOINT_DOFS] = self.push_ang_vel[due].double()
            self._backend.add_qvel(due, kick)
            self._steps_to_push[due] = self._push_interval
        return due

    def privileged(self) -> dict[str, torch.Tensor]:
        """The draws the critic sees, as (N, dim) terms of hiwalk.observation.PRIVILEGED_TERMS."""
        return {
            "push_lin_vel": self.push_lin_vel, "push_ang_vel": self.push_ang_vel,
            "friction": self.friction[:, None], "added_mass": self.added_mass[:, None],
            "com_offset": self.com_offset, "kp_scale": self.kp_scale[:, None], "kd_scale": self.kd_scale[:, None],
            "motor_strength": self.motor_strength[:, None],
            "joint_damping_scale": self.joint_damping_scale[:, None],
            "action_latency": self.latency[:, None].float(),
        }


class _MotorTable:
    """Per actuator (model order), the motor behind it: its model's peak torque and no-load speed (robot.yaml's
    torque and velocity limits of the motor model), the joint's own torque limit (the nominal force range), and
    which motor model it is (the draws per motor model index by it)."""

    def __init__(self, model: mujoco.MjModel, robot: Robot, device: torch.device) -> None:
        names = sorted(robot.motor_models)
        self.count = len(names)
        joints = {joint.name: joint for joint in robot.joints}
        actuated = [model.joint(model.actuator_trnid[a, 0]).name for a in range(model.nu)]
        motor = [joints[name].motor.model for name in actuated]

        def tensor(values: list[float]) -> torch.Tensor:
            return torch.tensor(values, dtype=torch.float32, device=device)

        self.actuator_model = torch.tensor([names.index(m.name) for m in motor], device=device)
        self.actuator_dof = torch.tensor([int(model.jnt_dofadr[model.joint(name).id]) for name in actuated],
                                         device=device)
        self.joint_model = torch.tensor([names.index(joints[name].motor.model.name) for name in robot.joint_names],
                                        device=device)
        self.peak_torque = tensor([m.torque_limit for m in motor])
        self.no_load_speed = tensor([m.velocity_limit for m in motor])
        self.joint_limit = tensor([float(model.actuator_forcerange[a, 1]) for a in range(model.nu)])
