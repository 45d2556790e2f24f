"""HiWalkEnv: the rsl-rl VecEnv over many randomised simulations of the Hi.

One policy step: clip the actions, turn them into joint targets around the default pose, subtract the encoder
bias (the motors see biased positions), run `decimation` physics steps with the PD in MuJoCo's actuators (each
environment's targets delayed by its drawn latency in MuJoCo's actuator delay, its torque limits set from its
motors' speeds at the start of the policy step), measure, reward, end fallen and timed-out episodes, reset them
with new randomisation, and observe. Every step is vectorised over environments; physics, gait, commands, randomisation,
rewards and observations each live in their own module.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TypeVar

import mujoco
import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from hiwalk.observation import ACTOR_TERMS, FrameStack, actor_frame, advance_gait_phase, critic_frame
from hiwalk.robot import Robot
from hiwalk.train.backend import MujocoBatchBackend, PhysicsBackend
from hiwalk.train.commands import CommandSampler
from hiwalk.train.config import ConfigError, TrainConfig, control_timing
from hiwalk.train.fused import fused
from hiwalk.train.gait import GaitReference
from hiwalk.train.randomization import DomainRandomizer, simulation_model
from hiwalk.train.rewards import RewardManager, RewardState
from hiwalk.train.terrain_curriculum import TerrainCurriculum, over_ground

T = TypeVar("T")
IMU_SENSORS = ("imu_quat", "imu_gyro")
DERIVED_FIELDS = ("sensordata", "site_xpos", "xpos", "cvel", "subtree_com", "cfrc_ext", "actuator_force")


class _ModelIndex:
    """Where the env's quantities sit in the MuJoCo model, from robot.yaml's names."""

    def __init__(self, model: mujoco.MjModel, robot: Robot, device: torch.device) -> None:
        def tensor(values: list[int]) -> torch.Tensor:
            return torch.tensor(values, dtype=torch.long, device=device)

        def site_on(body: str) -> int:
            body_id = model.body(body).id
            sites = [s for s in range(model.nsite) if model.site_bodyid[s] == body_id]
            if not sites:
                raise ConfigError(f"{robot.mjcf_path}: body {body} carries no site (expected a sole/hand site)")
            return sites[0]

        policy = robot.policy_joint_names
        self.policy_qpos = tensor([int(model.jnt_qposadr[model.joint(j).id]) for j in policy])
        self.policy_dofs = tensor([int(model.jnt_dofadr[model.joint(j).id]) for j in policy])
        self.policy_actuators = [model.actuator(j).id for j in policy]
        # column of the model-order target vector that drives each actuator
        self.actuator_joint = tensor([robot.joint_names.index(model.joint(model.actuator_trnid[a, 0]).name)
                                      for a in range(model.nu)])
        self.imu = []
        for name in IMU_SENSORS:
            sensor = model.sensor(name)
            self.imu += list(range(int(sensor.adr[0]), int(sensor.adr[0] + sensor.dim[0])))
        self.sites = [site_on(b) for b in (*robot.links.feet, *robot.links.hands)]
        self.site_bodies = [model.body(b).id for b in (*robot.links.feet, *robot.links.hands)]
        self.root_body = int(model.body_rootid[model.body(robot.links.base).id])
        self.knees = [model.body(b).id for b in robot.links.knees]
        foot_bodies = [model.body(b).id for b in robot.links.feet]
        colliding = sorted({int(model.geom_bodyid[g]) for g in range(model.ngeom)
                            if model.geom_bodyid[g] != 0 and (model.geom_contype[g] or model.geom_conaffinity[g])})
        self.contact_bodies = foot_bodies + [b for b in colliding if b not in foot_bodies]


def _one_torch_thread(method: Callable[..., T]) -> Callable[..., T]:
    """Run on one torch thread on the CPU: the env's tensors are small, and torch's worker threads would only
    compete with the physics threads for the cores (and spin in barriers while the cores are busy)."""
    @functools.wraps(method)
    def wrapper(self: HiWalkEnv, *args: Any, **kwargs: Any) -> T:
        if self.device.type != "cpu":
            return method(self, *args, **kwargs)
        threads = torch.get_num_threads()
        torch.set_num_threads(1)
        try:
            return method(self, *args, **kwargs)
        finally:
            torch.set_num_threads(threads)
    return wrapper


@dataclass
class _Snapshot:
    """One measurement: the rewards' state plus what only the observations use."""

    state: RewardState
    base_world_vel: torch.Tensor    # (N, 3)
    imu_quat: torch.Tensor          # (N, 4) w x y z, torso IMU site in the world
    imu_gyro: torch.Tensor          # (N, 3) IMU frame


def _make_backend(cfg: TrainConfig, model: mujoco.MjModel, device: torch.device) -> PhysicsBackend:
    if cfg.env.backend == "warp":
        from hiwalk.train.warp_backend import MujocoWarpBackend  # Warp only where asked for: hiwalk[gpu]

        return MujocoWarpBackend(model, cfg.env.num_envs, device, DERIVED_FIELDS)
    return MujocoBatchBackend(model, cfg.env.num_envs, cfg.env.num_threads, device, DERIVED_FIELDS)


class HiWalkEnv(VecEnv):
    """rsl-rl 5.5 VecEnv; observations {"policy": actor (N, actor_dim), "critic": critic (N, critic_dim)}."""

    def __init__(self, cfg: TrainConfig, robot: Robot, device: str | torch.device = "cpu", seed: int = 0,
                 compiled: bool = False) -> None:
        """`compiled`: fuse the tensor arithmetic of measuring, rewarding and observing with torch.compile
        (a minute or two of compiling at the first step, cached on disk after; the same results up to float
        rounding): training's choice. Eager (the default) starts at once: tests and short evaluations."""
        cfg.validate()
        spec = cfg.observation
        if len(robot.policy_joints) != dict(ACTOR_TERMS)["last_action"]:
            raise ConfigError(f"{robot.directory}: {len(robot.policy_joints)} policy joints, but the observation "
                              f"layout is built for {dict(ACTOR_TERMS)['last_action']}")
        timing = control_timing(cfg.env, robot)
        self.cfg, self.robot, self.device = cfg, robot, torch.device(device)
        self.num_envs, self.num_actions = cfg.env.num_envs, len(robot.policy_joints)
        self.policy_dt, self.decimation = timing.policy_dt, timing.decimation
        self._cycles_per_step = self.policy_dt / cfg.gait.cycle_time  # how far one step moves the gait clock
        self.max_episode_length = math.ceil(cfg.env.episode_length_s / self.policy_dt)
        self._episode_steps = torch.zeros(self.num_envs, dtype=torch.long, device=self.device)
        self._gait_phase = torch.zeros(self.num_envs, device=self.device)
        generator = torch.Generator(device=self.device).manual_seed(seed)
        self._generator = generator

        self.terrain = TerrainCurriculum.of(cfg.terrain, self.num_envs, self.device, generator)  # None: flat
        model = simulation_model(robot, cfg.randomization, timing.physics_timestep,
                                 self.terrain.map if self.terrain else None)
        self.backend = _make_backend(cfg, model, self.device)
        self._index = _ModelIndex(model, robot, self.device)
        self.gait = GaitReference(cfg.gait, robot, self.device)
        self.commands = CommandSampler(cfg.commands, self.num_envs, self.device, self.policy_dt, generator)
        self.randomizer = DomainRandomizer(cfg.randomization, robot, self.backend, self.policy_dt, generator)
        self.rewards = RewardManager(cfg.rewards, self.num_envs, self.device, self.policy_dt, cfg.gait.cycle_time,
                                     generator, policy_joint_names=robot.policy_joint_names, compiled=compiled)

        def constant(values: object) -> torch.Tensor:
            return torch.as_tensor(values, dtype=torch.float32, device=self.device)

        joints = robot.policy_joints
        self._policy_to_model = torch.as_tensor(robot.policy_to_model, device=self.device)
        self._default_model = constant(robot.array("default_position"))
        self._default = constant(robot.array("default_position", joints))
        self._limits = dict(position_limits=constant([j.position_limits for j in joints]),
                            velocity_limits=constant(robot.array("velocity_limit", joints)),
                            effort_limits=constant(robot.array("effort_limit", joints)))
        self._arm_index, self._thigh_index = self.gait.arm_index, self.gait.leg_index[:, 0]
        self._noise = constant(spec.noise_vector()) if cfg.randomization.enabled else None
        slots = dict(zip([name for name, _ in ACTOR_TERMS], _slices(ACTOR_TERMS), strict=True))
        self._joint_pos_slot = slots["joint_pos"]
        self._joint_pos_scale = constant(spec.scale_vector(ACTOR_TERMS)[self._joint_pos_slot])

        n = self.num_envs
        self.actions = torch.zeros(n, self.num_actions, device=self.device)
        self._last_actions = torch.zeros_like(self.actions)
        self._last_last_actions = torch.zeros_like(self.actions)
        self._feet_air_time = torch.zeros(n, 2, device=self.device)
        self._last_base_vel = torch.zeros(n, 3, device=self.device)
        self._last_joint_vel = torch.zeros(n, self.num_actions, device=self.device)
        like = self.actions
        self._actor_stack = FrameStack(torch, n, spec.actor_frames, spec.actor_frame_dim, like=like)
        self._critic_stack = FrameStack(torch, n, spec.critic_frames, spec.critic_frame_dim, like=like)

        self._derive = fused(self._derive_snapshot, compiled)
        self._frames = fused(self._build_frames, compiled)
        everyone = torch.arange(n, device=self.device)
        self._reset(everyone)
        self._observations = self._observe(self._measure(), reset_ids=everyone)

    # ----------------------------------------------------------------- VecEnv

    def get_observations(self) -> TensorDict:
        return self._observations

    @property
    def episode_length_buf(self) -> torch.Tensor:
        return self._episode_steps

    @episode_length_buf.setter
    def episode_length_buf(self, steps: torch.Tensor) -> None:
        """rsl-rl's `init_at_random_ep_len` spreads the episodes' starts this way: the gait clocks spread with them,
        as if each had walked that long, so the first rollouts do not step in unison."""
        self._episode_steps = steps
        self._gait_phase = (steps * self._cycles_per_step) % 1.0

    @_one_torch_thread
    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        clip = self.cfg.env.action_clip
        self._last_last_actions, self._last_actions = self._last_actions, self.actions
        self.actions = actions.to(self.device, torch.float32).clamp(-clip, clip)
        target = self._default_model.expand(self.num_envs, -1).clone()
        target.index_add_(1, self._policy_to_model, self.cfg.env.action_scale * self.actions)
        self.backend.set_ctrl((target - self.randomizer.encoder_bias)[:, self._index.actuator_joint])
        if self.randomizer.limits_torque:
            self.randomizer.limit_torques()
        self.backend.step(self.decimation)
        self._episode_steps += 1
        self.commands.step()
        self._gait_phase = advance_gait_phase(torch, self._gait_phase, self._cycles_per_step, self.commands.standing,
                                              self.cfg.gait.standing_clock)

        snapshot = self._measure()
        state = snapshot.state
        rewards = self.rewards.compute(state)
        self._feet_air_time = state.feet_air_time * ~state.foot_contact
        self._last_base_vel, self._last_joint_vel = snapshot.base_world_vel, state.joint_vel
        if self.terrain is not None:
            self.terrain.advance(state.base_quat, state.command[:, :2], self.policy_dt)

        fallen = (state.base_height < self.cfg.env.fall_height) | self.backend.unstable()
        fallen |= torch.acos(torch.clamp(-state.projected_gravity[:, 2], -1.0, 1.0)) > self.cfg.env.fall_tilt
        time_outs = (self._episode_steps >= self.max_episode_length) & ~fallen
        dones = fallen | time_outs
        extras: dict = {"time_outs": time_outs, "log": {}}
        reset_ids = dones.nonzero().squeeze(-1)
        if reset_ids.numel():
            extras["log"] = self._reset(reset_ids, fallen)
            snapshot = self._measure()
            self._last_base_vel[reset_ids] = snapshot.base_world_vel[reset_ids]
            self._last_joint_vel[reset_ids] = snapshot.state.joint_vel[reset_ids]
        self.randomizer.push()
        self._observations = self._observe(snapshot, reset_ids)
        return self._observations, rewards, dones.long(), extras

    def curriculum_state(self) -> dict[str, torch.Tensor]:
        """The per-environment curricula a checkpoint keeps (`CurriculumEnv`): push levels, terrain levels."""
        return {**self.randomizer.curriculum_state(), **(self.terrain.state() if self.terrain else {})}

    def load_curriculum_state(self, state: dict[str, torch.Tensor]) -> None:
        self.randomizer.load_curriculum_state(state)
        if self.terrain is not None and "terrain_level" in state:  # else: the levels start afresh
            self.terrain.load_state(state)

    # ----------------------------------------------------------------- internals

    def _reset(self, env_ids: torch.Tensor, fallen: torch.Tensor | None = None) -> dict[str, float]:
        log = {f"/rewards/{term}": value for term, value in self.rewards.reset(env_ids).items()}
        log["/env/episode_length_s"] = float(self._episode_steps[env_ids].float().mean()) * self.policy_dt
        if fallen is not None:
            log["/env/fall_fraction"] = float(fallen[env_ids].float().mean())
            self.randomizer.update_push_level(env_ids, fallen[env_ids])
            reach = float(self.randomizer.push_level.mean()) * self.cfg.randomization.push_lin_vel
            log["/env/push_lin_vel_reach"] = reach
            if self.terrain is not None:
                self.terrain.update(env_ids, self.backend.read("qpos")[env_ids, 0:2])
                log["/env/terrain_level"] = self.terrain.mean_level()
        self.randomizer.randomize(env_ids)
        qpos, qvel = self.randomizer.initial_state(env_ids)
        if self.terrain is not None:
            qpos[:, 0:3] += self.terrain.spawn(env_ids).double()
        held = (self._default_model - self.randomizer.encoder_bias[env_ids])[:, self._index.actuator_joint]
        self.backend.reset(env_ids, qpos, qvel, held)
        self.commands.resample(env_ids)
        self._episode_steps[env_ids] = 0
        for buffer in (self.actions, self._last_actions, self._last_last_actions, self._feet_air_time,
                       self._gait_phase):
            buffer[env_ids] = 0.0
        return log

    def _measure(self) -> _Snapshot:
        """Everything rewards and observations need, from the simulations' current state; changes nothing."""
        index, read = self._index, self.backend.read
        return self._derive(
            qpos=read("qpos"), qvel=read("qvel"), imu=read("sensordata", index.imu),
            sites=read("site_xpos", index.sites), cvel=read("cvel", index.site_bodies),
            root_com=read("subtree_com", [index.root_body]), forces=read("cfrc_ext", index.contact_bodies),
            knee_pos=read("xpos", index.knees), joint_torque=read("actuator_force", index.policy_actuators),
            gait_phase=self._gait_phase, command=self.commands.command,
            standing=self.commands.standing, feet_air_time=self._feet_air_time, last_base_vel=self._last_base_vel,
            last_joint_vel=self._last_joint_vel, actions=self.actions, last_actions=self._last_actions,
            last_last_actions=self._last_last_actions)

    def _derive_snapshot(self, *, qpos: torch.Tensor, qvel: torch.Tensor, imu: torch.Tensor, sites: torch.Tensor,
                         cvel: torch.Tensor, root_com: torch.Tensor, forces: torch.Tensor, knee_pos: torch.Tensor,
                         joint_torque: torch.Tensor, gait_phase: torch.Tensor, command: torch.Tensor,
                         standing: torch.Tensor, feet_air_time: torch.Tensor, last_base_vel: torch.Tensor,
                         last_joint_vel: torch.Tensor, actions: torch.Tensor, last_actions: torch.Tensor,
                         last_last_actions: torch.Tensor) -> _Snapshot:
        """The snapshot from the data read out of the simulations: tensor arithmetic only (so it compiles)."""
        index = self._index
        base_pos, base_quat = qpos[:, 0:3], qpos[:, 3:7]
        base_vel, base_ang_vel = qvel[:, 0:3], qvel[:, 3:6]
        # cvel is the body's spatial velocity about the tree's centre of mass; move it to each site
        site_vel = cvel[..., 3:] + torch.linalg.cross(cvel[..., :3], sites - root_com, dim=-1)
        hand_rel = _rotate_inverse(base_quat, site_vel[:, 2:] - base_vel[:, None]) \
            - torch.linalg.cross(base_ang_vel[:, None].expand(-1, 2, -1),
                                 _rotate_inverse(base_quat, sites[:, 2:] - base_pos[:, None]), dim=-1)
        foot_force = forces[:, :2, 5]
        foot_contact = foot_force > self.cfg.env.contact_force
        body_contact = (torch.linalg.vector_norm(forces[:, 2:, 3:], dim=-1) > self.cfg.env.contact_force).sum(1)
        first_contact = (feet_air_time > 0.0) & foot_contact
        joint_pos, joint_vel = qpos[:, index.policy_qpos], qvel[:, index.policy_dofs]
        ref, stance = self.gait.reference(gait_phase, standing)
        gravity = torch.zeros_like(base_pos)
        gravity[:, 2] = -1.0
        base_height, foot_pos = over_ground(self.terrain, base_pos, sites[:, :2])
        state = RewardState(
            dt=self.policy_dt, command=command,
            base_lin_vel=_rotate_inverse(base_quat, base_vel), base_ang_vel=base_ang_vel,
            projected_gravity=_rotate_inverse(base_quat, gravity), base_height=base_height,
            base_lin_acc=(base_vel - last_base_vel) / self.policy_dt, base_quat=base_quat,
            joint_pos=joint_pos, joint_vel=joint_vel,
            joint_acc=(joint_vel - last_joint_vel) / self.policy_dt, default_joint_pos=self._default,
            ref_joint_pos=ref, joint_torque=joint_torque, **self._limits,
            actions=actions, last_actions=last_actions, last_last_actions=last_last_actions,
            foot_pos=foot_pos, foot_vel=site_vel[:, :2], foot_contact=foot_contact,
            foot_contact_force=foot_force, feet_air_time=feet_air_time + self.policy_dt,
            first_contact=first_contact, knee_pos=knee_pos, stance_mask=stance,
            gait_phase=gait_phase, body_contact=body_contact, hand_vel=hand_rel,
            arm_pos=joint_pos[:, self._arm_index], arm_vel=joint_vel[:, self._arm_index],
            thigh_pos=joint_pos[:, self._thigh_index], thigh_vel=joint_vel[:, self._thigh_index],
            arm_default_pos=self._default[self._arm_index], thigh_default_pos=self._default[self._thigh_index],
            standing=standing,
        )
        return _Snapshot(state, base_vel, imu[:, 0:4], imu[:, 4:7])

    def _observe(self, snapshot: _Snapshot, reset_ids: torch.Tensor) -> TensorDict:
        noise = None
        if self._noise is not None:
            noise = self._noise * (2.0 * torch.rand(self.num_envs, self._noise.shape[0], device=self.device,
                                                    generator=self._generator) - 1.0)
        actor, critic = self._frames(snapshot, self.randomizer.encoder_bias, self.actions, noise,
                                     self.randomizer.privileged())
        self._actor_stack.push(actor)
        self._critic_stack.push(critic)
        if reset_ids.numel():
            self._actor_stack.reset(reset_ids, actor[reset_ids])
            self._critic_stack.reset(reset_ids, critic[reset_ids])
        return TensorDict({"policy": self._actor_stack.flat, "critic": self._critic_stack.flat},
                          batch_size=[self.num_envs], device=self.device)

    def _build_frames(self, snapshot: _Snapshot, encoder_bias: torch.Tensor, actions: torch.Tensor,
                      noise: torch.Tensor | None, privileged: dict[str, torch.Tensor]
                      ) -> tuple[torch.Tensor, torch.Tensor]:
        """This step's actor and critic frames: tensor arithmetic only (so it compiles)."""
        spec, state = self.cfg.observation, snapshot.state
        # the policy reads the motors' biased encoders; the critic the true joint positions
        bias = encoder_bias[:, self._policy_to_model]
        common = dict(phase=state.gait_phase, command=state.command, joint_vel=state.joint_vel,
                      last_action=actions, base_ang_vel=snapshot.imu_gyro, base_quat=snapshot.imu_quat)
        clean = actor_frame(torch, spec, joint_pos_rel=state.joint_pos - self._default, **common)
        actor = clean.clone()
        actor[:, self._joint_pos_slot] += bias * self._joint_pos_scale
        if noise is not None:
            actor = actor + noise
        critic = critic_frame(
            torch, spec, clean, ref_joint_pos_error=state.joint_pos - state.ref_joint_pos,
            base_lin_vel=state.base_lin_vel, base_height=state.base_height[:, None],
            foot_contact=state.foot_contact.float(), stance_mask=state.stance_mask.float(),
            foot_height=state.foot_pos[..., 2], **privileged)
        return actor, critic


def _slices(terms: tuple[tuple[str, int], ...]) -> list[slice]:
    ends = [sum(dim for _, dim in terms[:i + 1]) for i in range(len(terms))]
    return [slice(end - dim, end) for end, (_, dim) in zip(ends, terms, strict=True)]


def _rotate_inverse(quat_wxyz: torch.Tensor, vectors: torch.Tensor) -> torch.Tensor:
    """Express world vectors (N, ..., 3) in the frame of the rotations (N, 4)."""
    shape = (quat_wxyz.shape[0],) + (1,) * (vectors.dim() - 2) + (4,)
    q = quat_wxyz.reshape(shape).expand(*vectors.shape[:-1], 4)
    w, u = q[..., :1], q[..., 1:]
    t = 2.0 * torch.linalg.cross(u, vectors, dim=-1)
    return vectors - w * t + torch.linalg.cross(u, t, dim=-1)
