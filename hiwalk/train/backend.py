"""Physics behind a small interface, so that another simulator (mujoco-warp on a GPU) can replace MuJoCo's CPU
batch without touching observations, rewards or randomisation.

A backend holds `num_envs` simulations of one MuJoCo model. It takes and gives torch tensors (float32 on the
env's device), indexes simulations by sorted id tensors, and names data and model fields as MuJoCo does
(`qpos`, `site_xpos`, `geom_friction`, ...). Data read after `step` describe the state after the last substep:
positions and velocities (and the sensors and kinematics computed from them) exactly, acceleration-stage
values (contact forces `cfrc_ext`, `actuator_force`) as of the start of the last substep, as `mj_step` leaves them.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence

import mujoco
import numpy as np
import torch
from mujoco import batch as mujoco_batch

_BAD_STATE_WARNINGS = [int(w) for w in (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL,
                                         mujoco.mjtWarning.mjWARN_BADQACC)]


class PhysicsBackend(ABC):
    num_envs: int
    model: mujoco.MjModel       # the nominal model: sizes, names, ids and nominal parameters
    device: torch.device

    @abstractmethod
    def reset(self, env_ids: torch.Tensor, qpos: torch.Tensor, qvel: torch.Tensor, ctrl: torch.Tensor) -> None:
        """Restart the given simulations from (qpos, qvel) holding the controls `ctrl` (len(env_ids), nu), as if
        held since long before (a delayed actuator's history holds them too); derived fields recomputed."""

    @abstractmethod
    def set_ctrl(self, ctrl: torch.Tensor) -> None:
        """Controls (num_envs, nu) for the following steps."""

    @abstractmethod
    def add_qvel(self, env_ids: torch.Tensor, delta: torch.Tensor) -> None:
        """Add to the velocities of some simulations (a push), (len(env_ids), nv)."""

    @abstractmethod
    def step(self, nsteps: int) -> None:
        """Advance every simulation by nsteps physics steps."""

    @abstractmethod
    def unstable(self) -> torch.Tensor:
        """(num_envs,) bool: the state went non-finite or huge since the last reset (MuJoCo then restarts it)."""

    @abstractmethod
    def read(self, field: str, index: Sequence[int] | None = None) -> torch.Tensor:
        """A data field of every simulation, (num_envs, ...), optionally only the rows `index` of its first axis."""

    @abstractmethod
    def model_field(self, field: str) -> torch.Tensor:
        """Each simulation's values of a model field, (num_envs, ...)."""

    @abstractmethod
    def set_model_field(self, field: str, env_ids: torch.Tensor, values: torch.Tensor) -> None:
        """Give some simulations their own values of a model field, (len(env_ids), ...)."""

    @abstractmethod
    def update_constants(self, env_ids: torch.Tensor) -> None:
        """Recompute what MuJoCo derives from masses, inertias and armature (mj_setConst) after writing them."""


class MujocoBatchBackend(PhysicsBackend):
    """`mujoco.batch.Batch`: every simulation stepped in C threads with the GIL released."""

    def __init__(self, model: mujoco.MjModel, num_envs: int, num_threads: int, device: torch.device | str,
                 fields: Sequence[str]) -> None:
        """`fields` are the derived data fields `read` will be asked for; only those are copied out per step."""
        self.model = model
        self.num_envs = num_envs
        self.device = torch.device(device)
        self._batch = mujoco_batch.Batch(model, num_envs, num_threads)
        self._qpos = self._batch.bind("qpos")
        self._qvel = self._batch.bind("qvel")
        self._ctrl = self._batch.bind("ctrl")
        self._fields = {name: self._batch.bind(name) for name in fields}
        self._fields.update(qpos=self._qpos, qvel=self._qvel)
        self._history = self._batch.bind("history") if model.nhistory else None
        self._history_values = control_history_slots(model)

    @property
    def num_threads(self) -> int:
        return self._batch.nthread

    def _ids(self, env_ids: torch.Tensor) -> np.ndarray:
        return env_ids.detach().cpu().numpy().astype(np.int64)

    def _tensor(self, array: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(np.ascontiguousarray(array, dtype=np.float32)).to(self.device)

    def reset(self, env_ids: torch.Tensor, qpos: torch.Tensor, qvel: torch.Tensor, ctrl: torch.Tensor) -> None:
        ids = self._ids(env_ids)
        if not ids.size:
            return
        self._batch.reset(ids, stage=mujoco.mjtStage.mjSTAGE_NONE)
        self._qpos[ids] = qpos.detach().cpu().double().numpy()
        self._qvel[ids] = qvel.detach().cpu().double().numpy()
        held = ctrl.detach().cpu().double().numpy()
        self._ctrl[ids] = held
        if self._history is not None:
            self._history[ids[:, None, None], self._history_values] = held[:, :, None]
        self._batch.forward(ids)

    def set_ctrl(self, ctrl: torch.Tensor) -> None:
        self._ctrl[:] = ctrl.detach().cpu().double().numpy()

    def add_qvel(self, env_ids: torch.Tensor, delta: torch.Tensor) -> None:
        self._qvel[self._ids(env_ids)] += delta.detach().cpu().double().numpy()

    def step(self, nsteps: int) -> None:
        self._batch.step(nstep=nsteps, stage=mujoco.mjtStage.mjSTAGE_VEL)

    def unstable(self) -> torch.Tensor:
        counts = self._batch.warning[:, _BAD_STATE_WARNINGS, 0].sum(axis=1)
        return torch.from_numpy(counts > 0).to(self.device)

    def read(self, field: str, index: Sequence[int] | None = None) -> torch.Tensor:
        values = self._fields[field]
        return self._tensor(values if index is None else values[:, index])

    def model_field(self, field: str) -> torch.Tensor:
        values = self._batch.expanded(field)
        if values is None:
            nominal = getattr(self.model, field)
            values = np.broadcast_to(nominal, (self.num_envs, *nominal.shape))
        return self._tensor(values)

    def set_model_field(self, field: str, env_ids: torch.Tensor, values: torch.Tensor) -> None:
        self._batch.expand(field)[self._ids(env_ids)] = values.detach().cpu().double().numpy()

    def update_constants(self, env_ids: torch.Tensor) -> None:
        ids = self._ids(env_ids)
        if ids.size:
            self._batch.set_const(ids)


def control_history_slots(model: mujoco.MjModel) -> np.ndarray:
    """(nu, samples): where each delayed actuator keeps its past controls in MjData.history, found by letting
    mj_initCtrlHistory write a marker into a scratch MjData (empty without delayed actuators)."""
    samples = int(model.actuator_history[:, 0].max()) if model.nu and model.nhistory else 0
    slots = np.zeros((model.nu, samples), dtype=np.int64)
    if not samples:
        return slots
    data = mujoco.MjData(model)
    for actuator in range(model.nu):
        before = data.history.copy()
        count = int(model.actuator_history[actuator, 0])
        mujoco.mj_initCtrlHistory(model, data, actuator, None, np.full((count, 1), np.nan))
        slots[actuator] = np.flatnonzero(np.isnan(data.history) & ~np.isnan(before))
    return slots
