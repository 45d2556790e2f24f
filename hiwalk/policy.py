"""The trained policy at run time: one ONNX file, onnxruntime on the CPU, no torch.

The file carries its recurrent state as explicit inputs and outputs
(`obs, h_in[, c_in] -> actions, h_out[, c_out]`) and a metadata record that binds it to the robot it was
trained for (`hiwalk.policy_file`: the record's schema and the network's digest, verified on loading).
`OnnxPolicy` feeds the state back every step. The robot description is the authority: `check_compatible`
refuses a policy whose record disagrees with it (description, joint order, rate, default pose, gains,
observation size), `check_deployable` also one trained on commands outside what robot.yaml allows, and
`command_bounds` is what a command sent to the policy is clamped to.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import onnxruntime as ort
from onnxruntime.capi import onnxruntime_pybind11_state as ort_errors

from hiwalk.observation import ObservationSpec, ObservationSpecError
from hiwalk.policy_file import PolicyFileError, PolicyMetadata, read_policy_file
from hiwalk.robot import COMMAND_AXES, Robot

__all__ = ["OnnxPolicy", "PolicyFileError", "PolicyMetadata", "PolicyMismatchError", "check_compatible",
           "check_deployable", "command_bounds", "read_metadata"]

OBS_INPUT = "obs"
ACTIONS_OUTPUT = "actions"
FLOAT_TENSOR = "tensor(float)"
MAX_STATE_SIZE = 65_536  # layers x hidden of one recurrent state
# The exporter copies robot.yaml's values, so they agree exactly; the tolerance forgives a round trip through
# float32 (6e-8 relative), nothing that changes what a gain or a pose does.
TOLERANCE = {"rel_tol": 1e-6, "abs_tol": 1e-9}
_ORT_LOAD_ERRORS = (ort_errors.InvalidProtobuf, ort_errors.InvalidGraph, ort_errors.Fail,
                    ort_errors.InvalidArgument, ort_errors.NotImplemented, ort_errors.RuntimeException)


class PolicyMismatchError(ValueError):
    """A valid policy that does not fit this robot description or deployment; the message says what differs."""


class OnnxPolicy:
    """A loaded policy. `policy(obs)` takes `(obs_dim,)` -> `(action_dim,)`, or `(batch_size, obs_dim)` rows.

    Each call feeds the recurrent state of the previous call; `reset()` starts a new episode (zero state).
    """

    def __init__(self, path: str | Path, batch_size: int = 1) -> None:
        self.path = Path(path)
        self.batch_size = batch_size
        policy_file = read_policy_file(self.path)
        self.metadata = policy_file.metadata
        options = ort.SessionOptions()
        # One thread: at batch 1 threads only add jitter, and deploy shares the CPU with the CAN loop.
        options.intra_op_num_threads = 1
        options.inter_op_num_threads = 1
        try:
            # The bytes that were verified, not the path again: the file cannot change in between.
            self._session = ort.InferenceSession(policy_file.data, options, providers=["CPUExecutionProvider"])
        except _ORT_LOAD_ERRORS as exc:
            reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise PolicyFileError(f"{self.path}: not a loadable ONNX model ({reason})") from None
        self._state_inputs = self._check_signature()
        # Every buffer is allocated once and bound to the session (onnxruntime's I/O binding): a call copies the
        # observation in and the action out, and the state output of one call is the next call's input (the two
        # buffers of each state swap roles). This halves the per-call overhead of session.run at batch 1.
        self._obs = np.zeros((batch_size, self.metadata.obs_dim), np.float32)
        self._actions = np.zeros((batch_size, self.metadata.action_dim), np.float32)
        self._states = {name: (np.zeros((shape[0], batch_size, shape[2]), np.float32),
                               np.zeros((shape[0], batch_size, shape[2]), np.float32))
                        for name, shape in self._state_inputs.items()}
        self._bindings = [self._bind(self._obs, self._actions,
                                     {name: (pair[which], pair[1 - which]) for name, pair in self._states.items()})
                          for which in (0, 1)]
        self._current = 0  # which buffer of each state holds the state the next call reads
        # warm()'s own buffers, held here because a binding does not keep the arrays it points into alive.
        self._scratch = (np.zeros_like(self._obs), np.zeros_like(self._actions),
                         {name: (np.zeros_like(pair[0]), np.zeros_like(pair[0]))
                          for name, pair in self._states.items()})
        self._warm_binding = self._bind(*self._scratch)

    def _bind(self, obs: np.ndarray, actions: np.ndarray,
              states: dict[str, tuple[np.ndarray, np.ndarray]]) -> ort.IOBinding:
        """A binding that reads `obs` and each state's first array, and writes `actions` and its second."""
        binding = self._session.io_binding()
        binding.bind_ortvalue_input(OBS_INPUT, ort.OrtValue.ortvalue_from_numpy(obs))
        binding.bind_ortvalue_output(ACTIONS_OUTPUT, ort.OrtValue.ortvalue_from_numpy(actions))
        for name, (state_in, state_out) in states.items():
            binding.bind_ortvalue_input(name, ort.OrtValue.ortvalue_from_numpy(state_in))
            binding.bind_ortvalue_output(_output_name(name), ort.OrtValue.ortvalue_from_numpy(state_out))
        return binding

    def warm(self) -> None:
        """Run the network once on scratch buffers, leaving the recurrent state and the last action as they
        were: its weights and code come into the caches before a call that must be fast."""
        self._session.run_with_iobinding(self._warm_binding)

    @property
    def is_recurrent(self) -> bool:
        return bool(self._state_inputs)

    def reset(self, rows: np.ndarray | list[int] | None = None) -> None:
        """Zero the recurrent state of all rows, or of the given rows (batch indices)."""
        for buffers in self._states.values():
            state = buffers[self._current]
            if rows is None:
                state[...] = 0.0
            else:
                state[:, rows] = 0.0

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float32)
        single = obs.ndim == 1 and self.batch_size == 1
        batch = obs[None] if single else obs
        if batch.shape != (self.batch_size, self.metadata.obs_dim):
            expected = f"({self.metadata.obs_dim},)" if self.batch_size == 1 else ""
            expected += f"{' or ' if expected else ''}({self.batch_size}, {self.metadata.obs_dim})"
            raise ValueError(f"{self.path}: expected an observation of shape {expected}, got {obs.shape}")
        self._obs[...] = batch
        self._session.run_with_iobinding(self._bindings[self._current])
        self._current = 1 - self._current
        return self._actions[0].copy() if single else self._actions.copy()

    def _check_signature(self) -> dict[str, tuple[int, int, int]]:
        """The state inputs and their (layers, batch, hidden) shapes; the graph must match its metadata."""
        inputs = {i.name: i for i in self._session.get_inputs()}
        outputs = {o.name: o for o in self._session.get_outputs()}
        if OBS_INPUT not in inputs or ACTIONS_OUTPUT not in outputs:
            raise PolicyFileError(f"{self.path}: expected an input {OBS_INPUT!r} and an output "
                                  f"{ACTIONS_OUTPUT!r}, got inputs {sorted(inputs)} and outputs "
                                  f"{sorted(outputs)}")
        for arg in (*inputs.values(), *outputs.values()):
            if arg.type != FLOAT_TENSOR:
                raise PolicyFileError(f"{self.path}: {arg.name} is a {arg.type}, expected a {FLOAT_TENSOR}")
        obs_shape, action_shape = inputs[OBS_INPUT].shape, outputs[ACTIONS_OUTPUT].shape
        if (len(obs_shape), len(action_shape)) != (2, 2) or (obs_shape[-1], action_shape[-1]) != (
                self.metadata.obs_dim, self.metadata.action_dim):
            raise PolicyFileError(f"{self.path}: the network maps {obs_shape} -> {action_shape} but its "
                                  f"metadata says (batch, {self.metadata.obs_dim}) -> "
                                  f"(batch, {self.metadata.action_dim})")
        states = {name: arg.shape for name, arg in inputs.items() if name != OBS_INPUT}
        for name, shape in states.items():
            output = outputs.get(_output_name(name))
            if output is None or len(shape) != 3 or output.shape != shape:
                raise PolicyFileError(f"{self.path}: state input {name!r} needs a matching output "
                                      f"{_output_name(name)!r} of shape (layers, batch, hidden)")
            layers, batch, hidden = shape
            if not (isinstance(layers, int) and isinstance(hidden, int) and layers >= 1 and hidden >= 1
                    and layers * hidden <= MAX_STATE_SIZE):
                raise PolicyFileError(f"{self.path}: state {name!r} of shape {shape}, expected fixed layers x "
                                      f"hidden sizes of at most {MAX_STATE_SIZE} values")
            if batch != self.batch_size and not isinstance(batch, str):
                raise PolicyFileError(f"{self.path}: the network has a fixed batch of {batch}, "
                                      f"asked for {self.batch_size}")
        return states


def _output_name(state_input: str) -> str:
    return state_input.removesuffix("_in") + "_out"


def read_metadata(path: str | Path) -> PolicyMetadata:
    """The metadata record of a policy file (after checking the graph matches it)."""
    return OnnxPolicy(path).metadata


def check_compatible(metadata: PolicyMetadata, robot: Robot, where: str | Path = "policy") -> None:
    """Raise PolicyMismatchError naming every field of the record that disagrees with the robot description."""
    _refuse(where, robot, _mismatches(metadata, robot))


def check_deployable(metadata: PolicyMetadata, robot: Robot, where: str | Path = "policy",
                     pinned: str | None = None) -> None:
    """check_compatible, and what this robot allows: trained command ranges inside robot.yaml's
    command_limits and including zero (stop); the network digest among robot.yaml's policy_digests and equal
    to `pinned`, where given."""
    problems = _mismatches(metadata, robot)
    for axis in COMMAND_AXES:
        (low, high), (least, most) = metadata.commands[axis], robot.command_limits[axis]
        if low < least or high > most:
            problems.append(f"commands.{axis}: trained on [{low:g}, {high:g}], outside robot.yaml "
                            f"command_limits.{axis} [{least:g}, {most:g}]")
        elif not low <= 0.0 <= high:  # the clamp would turn the operator's stop into motion
            problems.append(f"commands.{axis}: trained on [{low:g}, {high:g}], which leaves out 0: a stop "
                            "command would be clamped to motion")
    digest = metadata.network_sha256
    if robot.policy_digests is not None and digest not in robot.policy_digests:
        problems.append(f"network sha256 {digest} is not among robot.yaml policy_digests "
                        f"({len(robot.policy_digests)} allowed)")
    if pinned is not None and digest != pinned:
        problems.append(f"network sha256 {digest}, --policy-digest pins {pinned}")
    _refuse(where, robot, problems)


def command_bounds(metadata: PolicyMetadata, robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) per command axis (vx, vy, wz): what the policy was trained on and robot.yaml allows."""
    trained = np.array([metadata.commands[axis] for axis in COMMAND_AXES])
    allowed = np.array([robot.command_limits[axis] for axis in COMMAND_AXES])
    return np.maximum(trained[:, 0], allowed[:, 0]), np.minimum(trained[:, 1], allowed[:, 1])


def command_deadband(metadata: PolicyMetadata) -> np.ndarray:
    """Per command axis (vx, vy, wz), the magnitude under which training drew that axis as zero (zeros for a
    policy file from before the deadband)."""
    return np.array(metadata.commands.get("standing_deadband", (0.0, 0.0, 0.0)), dtype=float)


def zero_within_deadband(command: np.ndarray, deadband: np.ndarray) -> np.ndarray:
    """`command` (..., 3: vx, vy, wz) with each axis zero where it is within `deadband` (command_deadband): the
    policy met only standing there."""
    return np.where(np.abs(command) < deadband, 0.0, command)


def _refuse(where: str | Path, robot: Robot, problems: list[str]) -> None:
    if problems:
        raise PolicyMismatchError(f"{where}: does not fit robot {robot.name} ({robot.directory}): "
                                  + "; ".join(problems))


def _mismatches(metadata: PolicyMetadata, robot: Robot) -> list[str]:
    problems = []
    if metadata.robot_name != robot.name:
        problems.append(f"trained for robot {metadata.robot_name!r}, this is {robot.name!r}")
    if metadata.description_hash != robot.description_hash:
        problems.append(f"description hash {metadata.description_hash} != {robot.description_hash} (joint "
                        "order, defaults, gains, limits or kinematics changed since training)")
    if metadata.joint_names != robot.policy_joint_names:
        if len(metadata.joint_names) != len(robot.policy_joint_names):
            problems.append(f"{len(metadata.joint_names)} policy joints, the robot has "
                            f"{len(robot.policy_joint_names)}")
        else:
            pairs = zip(metadata.joint_names, robot.policy_joint_names, strict=True)
            i = next(i for i, (ours, theirs) in enumerate(pairs) if ours != theirs)
            problems.append(f"joint order differs at action {i}: policy {metadata.joint_names[i]!r}, "
                            f"robot {robot.policy_joint_names[i]!r}")
    if not math.isclose(metadata.policy_rate_hz, robot.policy_rate_hz, **TOLERANCE):
        problems.append(f"policy rate {metadata.policy_rate_hz:g} Hz, the robot runs "
                        f"{robot.policy_rate_hz:g} Hz")
    if metadata.action_dim != len(robot.policy_joints):
        problems.append(f"{metadata.action_dim} actions for {len(robot.policy_joints)} policy joints")
    else:
        for name, field in (("default_joint_pos", "default_position"), ("kp", "kp"), ("kd", "kd")):
            problems.extend(_differences(name, getattr(metadata, name), robot, field))
    try:
        built = ObservationSpec.from_dict(metadata.observation).actor_dim
    except ObservationSpecError as exc:
        problems.append(f"its observation spec does not fit this code ({exc})")
    else:
        if built != metadata.obs_dim:
            problems.append(f"the network takes {metadata.obs_dim} observation values, its observation spec "
                            f"builds {built}")
    return problems


def _differences(name: str, recorded: tuple[float, ...], robot: Robot, field: str) -> list[str]:
    """`kp differs from robot.yaml at l_knee (300 vs 60), ...`: the joints whose value is not robot.yaml's."""
    joints = robot.policy_joints
    wanted = robot.array(field, joints)
    differ = [f"{joint.name} ({value:g} vs {expected:g})"
              for joint, value, expected in zip(joints, recorded, wanted, strict=True)
              if not math.isclose(value, expected, **TOLERANCE)]
    if not differ:
        return []
    shown = ", ".join(differ[:3]) + (f" and {len(differ) - 3} more" if len(differ) > 3 else "")
    return [f"{name} differs from robot.yaml at {shown}"]
