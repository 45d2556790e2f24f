"""MuJoCo Warp behind `PhysicsBackend`: every simulation a world of one batched Warp model, on a GPU or on
Warp's CPU device.

The state and the randomised model fields are Warp arrays that torch reads and writes in place (`wp.to_torch`
shares their memory), so nothing crosses between host and device per step. Each randomised model field is given
one row per world when the model is put on the device (`put_model(batch_sizes=...)`, as mjlab expands its
randomised fields), so that writing a world's row changes that world only. The `nsteps` physics steps of a
policy step are captured once as a graph (a CUDA graph on a GPU, Warp's own on its CPU device) and replayed.
MuJoCo Warp computes in float32, MuJoCo's CPU batch in float64: their trajectories agree within the tolerance
docs/training.md states, not bit for bit.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager

import mujoco
import torch
import warp as wp

wp.config.log_level = wp.LOG_WARNING   # before mujoco_warp initialises Warp: no line per kernel module loaded
import mujoco_warp as mjw  # noqa: E402

from hiwalk.train.backend import PhysicsBackend, control_history_slots  # noqa: E402

# The model fields DomainRandomizer writes per simulation: each gets a row per world.
RANDOMIZED_FIELDS = ("geom_friction", "geom_solref", "body_mass", "body_inertia", "body_ipos", "actuator_gainprm",
                     "actuator_biasprm", "actuator_delay", "actuator_forcerange", "dof_damping", "dof_armature",
                     "dof_frictionloss")
# What set_const derives from masses, inertias and armature: per world as well, or every world would get the
# constants of the last one computed.
DERIVED_CONSTANTS = ("body_subtreemass", "body_invweight0", "dof_invweight0", "actuator_acc0")
# MuJoCo restarts a simulation whose qpos, qvel or qacc is not finite or beyond this (mjMAXVAL); Warp does not,
# so the backend does it, as mj_checkPos/Vel/Acc would.
_MAX_VALUE = 1e10
# Contacts and constraint rows each world has room for: a fallen Hi touches the floor with many boxes, and
# every joint's friction loss is a constraint row of its own. Warp drops what does not fit, so these are generous.
CONTACTS_PER_WORLD = 64
CONSTRAINT_ROWS_PER_WORLD = 320


class MujocoWarpBackend(PhysicsBackend):
    def __init__(self, model: mujoco.MjModel, num_envs: int, device: torch.device | str,
                 fields: Sequence[str]) -> None:
        """`device`: "cpu" (Warp's CPU device: tests) or "cuda:N". `fields`: the derived data fields `read` will
        be asked for (all of Warp's are on the device anyway; these are the ones kept across a reset)."""
        self.model = model
        self.num_envs = num_envs
        self.device = torch.device(device)
        wp.init()
        self._wp_device = wp.get_device(str(self.device))
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        with wp.ScopedDevice(self._wp_device):
            self._m = mjw.put_model(model, batch_sizes=dict.fromkeys(RANDOMIZED_FIELDS + DERIVED_CONSTANTS,
                                                                     num_envs))
            # cfrc_ext is read every step; MuJoCo's CPU step computes it for the same reason (rne_postconstraint)
            self._m.opt.run_rne_postconstraint = True
            # MuJoCo's CPU step stops its solver at (ls_)iterations silently; Warp would print a line per world
            # each time. Its warnings of contacts or constraint rows that did not fit stay on.
            self._m.opt.warn_overflow &= ~(mjw.OverflowType.ITERATIONS | mjw.OverflowType.LS_ITERATIONS)
            self._d = mjw.put_data(model, data, nworld=num_envs, nconmax=CONTACTS_PER_WORLD,
                                   njmax=CONSTRAINT_ROWS_PER_WORLD)
        self._qpos = wp.to_torch(self._d.qpos)
        self._qvel = wp.to_torch(self._d.qvel)
        self._qacc = wp.to_torch(self._d.qacc)
        self._ctrl = wp.to_torch(self._d.ctrl)
        self._history = wp.to_torch(self._d.history) if model.nhistory else None
        self._history_slots = torch.as_tensor(control_history_slots(model), device=self.device)
        self._kept = tuple(fields)
        self._model_fields = {name: wp.to_torch(getattr(self._m, name)) for name in RANDOMIZED_FIELDS}
        self._unstable = torch.zeros(num_envs, dtype=torch.bool, device=self.device)
        self._graphs: dict[int, wp.Graph] = {}
        self._compiled_steps: set[int] = set()

    @contextmanager
    def _on_device(self) -> Iterator[None]:
        """Warp's work on this device, ordered with torch's: on CUDA, Warp's stream waits for what torch queued
        before, and torch's stream waits for what Warp queued inside."""
        with wp.ScopedDevice(self._wp_device):
            if not self._wp_device.is_cuda:
                yield
                return
            torch_stream = wp.stream_from_torch(torch.cuda.current_stream(self.device))
            warp_stream = self._wp_device.stream
            warp_stream.wait_stream(torch_stream)
            yield
            torch_stream.wait_stream(warp_stream)

    def _mask(self, env_ids: torch.Tensor) -> torch.Tensor:
        mask = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        mask[env_ids] = True
        return mask

    def _data_field(self, field: str) -> torch.Tensor:
        return wp.to_torch(getattr(self._d, field))

    def _restart(self, mask: torch.Tensor, qpos: torch.Tensor, qvel: torch.Tensor, ctrl: torch.Tensor) -> None:
        """Worlds in `mask` start again from (qpos, qvel) holding ctrl; the others keep every field as it was
        (Warp's forward runs on every world: the acceleration-stage fields of the others are put back)."""
        kept = {name: self._data_field(name).clone() for name in self._kept}
        with self._on_device():
            mjw.reset_data(self._m, self._d, reset=wp.from_torch(mask))
        self._qpos[mask] = qpos.to(self._qpos.dtype)
        self._qvel[mask] = qvel.to(self._qvel.dtype)
        self._ctrl[mask] = ctrl.to(self._ctrl.dtype)
        if self._history is not None and self._history_slots.numel():
            held = self._history[mask]
            held[:, self._history_slots] = ctrl.to(held.dtype)[:, :, None]
            self._history[mask] = held
        with self._on_device():
            mjw.forward(self._m, self._d)
        others = ~mask
        for name, before in kept.items():
            self._data_field(name)[others] = before[others]
        self._unstable[mask] = False

    def reset(self, env_ids: torch.Tensor, qpos: torch.Tensor, qvel: torch.Tensor, ctrl: torch.Tensor) -> None:
        if env_ids.numel():
            self._restart(self._mask(env_ids), qpos, qvel, ctrl)

    def set_ctrl(self, ctrl: torch.Tensor) -> None:
        self._ctrl.copy_(ctrl)

    def add_qvel(self, env_ids: torch.Tensor, delta: torch.Tensor) -> None:
        self._qvel[env_ids] += delta.to(self._qvel.dtype)

    def step(self, nsteps: int) -> None:
        with self._on_device():
            graph = self._graphs.get(nsteps)
            if graph is not None:
                wp.capture_launch(graph)
            elif nsteps in self._compiled_steps:
                # replaying the launches without Python is the point on a GPU, and 10x faster on Warp's CPU too
                with wp.ScopedCapture() as capture:
                    self._step_eagerly(nsteps)
                self._graphs[nsteps] = capture.graph
                wp.capture_launch(capture.graph)
            else:
                # the first call compiles the kernels (a graph cannot capture a compile) and steps eagerly
                self._step_eagerly(nsteps)
                self._compiled_steps.add(nsteps)
        self._restart_diverged()

    def _step_eagerly(self, nsteps: int) -> None:
        for _ in range(nsteps):
            mjw.step(self._m, self._d)
        # mj_step leaves kinematics and sensors of the state before its last integration; the interface
        # promises them of the state after it, as MuJoCo's batch recomputes them (stage mjSTAGE_VEL)
        mjw.fwd_position(self._m, self._d)
        mjw.sensor_pos(self._m, self._d)
        mjw.fwd_velocity(self._m, self._d)
        mjw.sensor_vel(self._m, self._d)

    def _restart_diverged(self) -> None:
        """As MuJoCo does with a bad state: restart it from the model's qpos0, and remember it until reset."""
        bad = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        for state in (self._qpos, self._qvel, self._qacc):
            bad |= ~(state.abs() < _MAX_VALUE).all(dim=1)  # NaN compares false
        if not bool(bad.any()):
            return
        k = int(bad.sum())
        qpos0 = torch.as_tensor(self.model.qpos0, dtype=self._qpos.dtype, device=self.device).expand(k, -1)
        self._restart(bad, qpos0, torch.zeros(k, self.model.nv, device=self.device), self._ctrl[bad])
        self._unstable |= bad

    def unstable(self) -> torch.Tensor:
        return self._unstable.clone()

    def read(self, field: str, index: Sequence[int] | None = None) -> torch.Tensor:
        values = self._data_field(field)
        # a view of the live state without an index: the caller derives from it before the next step
        return values if index is None else values[:, list(index)]

    def model_field(self, field: str) -> torch.Tensor:
        values = wp.to_torch(getattr(self._m, field))
        return values.expand(self.num_envs, *values.shape[1:]).clone()

    def set_model_field(self, field: str, env_ids: torch.Tensor, values: torch.Tensor) -> None:
        if field not in self._model_fields:
            raise KeyError(f"model field {field!r} is shared by every world in the Warp backend; "
                           f"per-world fields: {', '.join(RANDOMIZED_FIELDS)}")
        target = self._model_fields[field]
        target[env_ids] = values.to(target.dtype).reshape(len(env_ids), *target.shape[1:])

    def update_constants(self, env_ids: torch.Tensor) -> None:
        # set_const has no world mask: it recomputes every world, which leaves the others' constants as they
        # were; the kinematics it restores are those of each world's unchanged qpos
        if env_ids.numel():
            with self._on_device():
                mjw.set_const(self._m, self._d)
