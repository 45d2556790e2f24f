"""Domain randomisation: each environment's own robot, floor, motors, delays, pushes and initial state.

Physical parameters are drawn per environment at every reset and written into that simulation's own model
fields through the backend (no MjModel per environment); mj_setConst follows where MuJoCo derives constants from
them. Pushes kick the base velocity on a per-environment timer. The draws stay available for the critic.
"""

from __future__ import annotations

import torch

from hiwalk.robot import Robot
from hiwalk.train.backend import PhysicsBackend
from hiwalk.train.config import ConfigError, RandomizationConfig

FREE_JOINT_DOFS = 6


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
        self._joint_dofs = torch.tensor([model.jnt_dofadr[model.joint(j).id] for j in robot.joint_names],
                                        device=device)
        self._joint_qpos = torch.tensor([model.jnt_qposadr[model.joint(j).id] for j in robot.joint_names],
                                        device=device)
        self._joint_limits = torch.tensor(model.jnt_range[[model.joint(j).id for j in robot.joint_names]],
                                          dtype=torch.float64, device=device)
        self._default_qpos = torch.tensor(model.key("default").qpos, dtype=torch.float64, device=device)
        self._nominal = {name: backend.model_field(name)[0].double() for name in (
            "geom_friction", "body_mass", "body_inertia", "body_ipos", "actuator_gainprm", "actuator_biasprm",
            "actuator_forcerange", "dof_damping", "dof_armature", "dof_frictionloss")}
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
        self.joint_damping_scale, self.joint_armature_scale = ones(), ones()
        self.joint_frictionloss = torch.zeros(n, device=device)
        self.encoder_bias = torch.zeros(n, len(robot.joint_names), device=device)
        self.latency = torch.zeros(n, dtype=torch.long, device=device)
        self.push_lin_vel = torch.zeros(n, 2, device=device)
        self.push_ang_vel = torch.zeros(n, 3, device=device)
        self._steps_to_push = torch.full((n,), self._push_interval, dtype=torch.long, device=device)

    @property
    def max_latency(self) -> int:
        return self.cfg.action_latency_steps[1] if self.enabled else 0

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
        self.joint_armature_scale[env_ids] = self._uniform(cfg.joint_armature_scale, k)
        self.joint_frictionloss[env_ids] = self._uniform(cfg.joint_frictionloss, k)
        self.encoder_bias[env_ids] = self._uniform(cfg.encoder_bias, k, self.encoder_bias.shape[1])
        low, high = cfg.action_latency_steps
        self.latency[env_ids] = torch.randint(low, high + 1, (k,), device=self._device, generator=self._generator)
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
        set_field("geom_friction", env_ids, friction)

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
        for name, value in (("dof_damping", self.joint_damping_scale), ("dof_armature", self.joint_armature_scale)):
            field = per_env(name)
            field[:, dofs] *= value[env_ids, None].double()
            set_field(name, env_ids, field)
        frictionloss = per_env("dof_frictionloss")
        frictionloss[:, dofs] = self.joint_frictionloss[env_ids, None].double()
        set_field("dof_frictionloss", env_ids, frictionloss)
        # masses, inertias, CoM and armature feed mj_setConst's derived quantities
        self._backend.update_constants(env_ids)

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
            self.push_lin_vel[due] = self._uniform((-cfg.push_lin_vel, cfg.push_lin_vel), k, 2)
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


class ActionDelay:
    """Joint targets reach the motors a per-environment number of policy steps late (0: at once)."""

    def __init__(self, num_envs: int, max_delay: int, initial: torch.Tensor) -> None:
        self._history = initial.expand(max_delay + 1, num_envs, -1).clone()
        self._head = 0

    def reset(self, env_ids: torch.Tensor, target: torch.Tensor) -> None:
        """Make the history of these environments hold `target` (e.g. the default pose)."""
        self._history[:, env_ids] = target

    def __call__(self, target: torch.Tensor, delay: torch.Tensor) -> torch.Tensor:
        """Record this step's targets (N, dim) and return those of `delay` (N,) steps ago."""
        length = self._history.shape[0]
        if length == 1:
            return target
        self._head = (self._head + 1) % length
        self._history[self._head] = target
        slots = ((self._head - delay) % length).view(1, -1, 1).expand(1, -1, target.shape[1])
        return self._history.gather(0, slots)[0]
