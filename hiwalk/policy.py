"""The trained policy at run time: one ONNX file, onnxruntime on the CPU, no torch.

The file carries its recurrent state as explicit inputs and outputs
(`obs, h_in[, c_in] -> actions, h_out[, c_out]`) and a JSON metadata record that binds it to the robot it was
trained for. `OnnxPolicy` feeds the state back every step; `check_compatible` refuses a policy trained for
another description, joint order, rate or observation size.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import onnxruntime as ort
from onnxruntime.capi import onnxruntime_pybind11_state as ort_errors

from hiwalk.observation import ObservationSpec, ObservationSpecError
from hiwalk.robot import Robot

METADATA_KEY = "hiwalk_policy"
FORMAT = "hiwalk-policy/1"
OBS_INPUT = "obs"
ACTIONS_OUTPUT = "actions"
_ORT_LOAD_ERRORS = (ort_errors.InvalidProtobuf, ort_errors.InvalidGraph, ort_errors.Fail,
                    ort_errors.InvalidArgument, ort_errors.NotImplemented, ort_errors.RuntimeException)


class PolicyFileError(ValueError):
    """A file that is not a usable hiwalk ONNX policy; the message names the file."""


class PolicyMismatchError(ValueError):
    """A valid policy trained for a different robot description; the message says what differs."""


@dataclass(frozen=True)
class PolicyMetadata:
    """What a policy needs from the deployment to act as it did in training."""

    robot_name: str
    description_hash: str
    joint_names: tuple[str, ...]  # policy joints, action order
    policy_rate_hz: float
    observation: dict[str, Any]  # ObservationSpec.to_dict(): layout, frames, scales
    obs_dim: int
    action_dim: int
    action_scale: float
    action_clip: float
    default_joint_pos: tuple[float, ...]  # action order
    kp: tuple[float, ...]
    kd: tuple[float, ...]
    cycle_time: float
    commands: dict[str, Any]  # the command ranges it was trained on
    arch: str
    iteration: int
    env_steps: int
    format: str = FORMAT

    def to_json(self) -> str:
        return json.dumps(asdict(self), sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> PolicyMetadata:
        """Parse and type-check; raises ValueError naming the first bad field."""
        data = json.loads(text)
        if not isinstance(data, dict):
            raise ValueError("expected a JSON object")
        if data.get("format") != FORMAT:
            raise ValueError(f"format: expected {FORMAT!r}, got {data.get('format')!r}")
        names = {f.name for f in fields(cls)}
        missing = sorted(names - set(data))
        if missing:
            raise ValueError(f"missing field {missing[0]!r}")
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(f"unknown field {unknown[0]!r}")
        for key in ("robot_name", "description_hash", "arch"):
            _expect(isinstance(data[key], str) and data[key], key, "a non-empty string", data[key])
        for key in ("obs_dim", "action_dim"):
            _expect(_is_int(data[key]) and data[key] >= 1, key, "an integer >= 1", data[key])
        for key in ("iteration", "env_steps"):
            _expect(_is_int(data[key]) and data[key] >= 0, key, "an integer >= 0", data[key])
        for key in ("policy_rate_hz", "action_scale", "action_clip", "cycle_time"):
            _expect(_is_number(data[key]) and data[key] > 0, key, "a number > 0", data[key])
        for key in ("observation", "commands"):
            _expect(isinstance(data[key], dict), key, "an object", data[key])
        names = data["joint_names"]
        names_ok = isinstance(names, list) and all(isinstance(n, str) for n in names)
        _expect(names_ok and len(names) == data["action_dim"], "joint_names",
                f"a list of {data['action_dim']} names", names)
        for key in ("default_joint_pos", "kp", "kd"):
            value = data[key]
            ok = isinstance(value, list) and len(value) == data["action_dim"] and all(map(_is_number, value))
            _expect(ok, key, f"a list of {data['action_dim']} numbers", value)
        tuples = {k: tuple(data[k]) for k in ("joint_names", "default_joint_pos", "kp", "kd")}
        return cls(**{**data, **tuples})


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _expect(ok: bool, key: str, expected: str, value: Any) -> None:
    if not ok:
        raise ValueError(f"{key}: expected {expected}, got {value!r}")


class OnnxPolicy:
    """A loaded policy. `policy(obs)` takes `(obs_dim,)` -> `(action_dim,)`, or `(batch_size, obs_dim)` rows.

    Each call feeds the recurrent state of the previous call; `reset()` starts a new episode (zero state).
    """

    def __init__(self, path: str | Path, batch_size: int = 1) -> None:
        self.path = Path(path)
        self.batch_size = batch_size
        if not self.path.is_file():
            raise PolicyFileError(f"{self.path}: no such file (expected an ONNX policy exported by hiwalk)")
        options = ort.SessionOptions()
        # One thread: at batch 1 threads only add jitter, and deploy shares the CPU with the CAN loop.
        options.intra_op_num_threads = 1
        options.inter_op_num_threads = 1
        try:
            self._session = ort.InferenceSession(str(self.path), options, providers=["CPUExecutionProvider"])
        except _ORT_LOAD_ERRORS as exc:
            reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise PolicyFileError(f"{self.path}: not a loadable ONNX model ({reason})") from None
        self.metadata = _metadata_of(self._session, self.path)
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
        inputs = {i.name: i.shape for i in self._session.get_inputs()}
        outputs = {o.name: o.shape for o in self._session.get_outputs()}
        if OBS_INPUT not in inputs or ACTIONS_OUTPUT not in outputs:
            raise PolicyFileError(f"{self.path}: expected an input {OBS_INPUT!r} and an output "
                                  f"{ACTIONS_OUTPUT!r}, got inputs {sorted(inputs)} and outputs "
                                  f"{sorted(outputs)}")
        obs_size, action_size = inputs[OBS_INPUT][-1], outputs[ACTIONS_OUTPUT][-1]
        if (obs_size, action_size) != (self.metadata.obs_dim, self.metadata.action_dim):
            raise PolicyFileError(f"{self.path}: the network maps {obs_size} -> {action_size} values but its "
                                  f"metadata says {self.metadata.obs_dim} -> {self.metadata.action_dim}")
        states = {name: shape for name, shape in inputs.items() if name != OBS_INPUT}
        for name, shape in states.items():
            if _output_name(name) not in outputs or len(shape) != 3:
                raise PolicyFileError(f"{self.path}: state input {name!r} needs a matching output "
                                      f"{_output_name(name)!r} of shape (layers, batch, hidden)")
            if shape[1] != self.batch_size and not isinstance(shape[1], str):
                raise PolicyFileError(f"{self.path}: the network has a fixed batch of {shape[1]}, "
                                      f"asked for {self.batch_size}")
        return states


def _output_name(state_input: str) -> str:
    return state_input.removesuffix("_in") + "_out"


def read_metadata(path: str | Path) -> PolicyMetadata:
    """The metadata record of a policy file (after checking the graph matches it)."""
    return OnnxPolicy(path).metadata


def _metadata_of(session: ort.InferenceSession, path: Path) -> PolicyMetadata:
    text = session.get_modelmeta().custom_metadata_map.get(METADATA_KEY)
    if text is None:
        raise PolicyFileError(f"{path}: an ONNX model without {METADATA_KEY!r} metadata, not a hiwalk policy "
                              "(export it with hiwalk-export)")
    try:
        return PolicyMetadata.from_json(text)
    except ValueError as exc:
        raise PolicyFileError(f"{path}: bad policy metadata: {exc}") from None


def check_compatible(metadata: PolicyMetadata, robot: Robot, where: str | Path = "policy") -> None:
    """Raise PolicyMismatchError listing every way the policy does not fit this robot description."""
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
    if metadata.policy_rate_hz != robot.policy_rate_hz:
        problems.append(f"policy rate {metadata.policy_rate_hz:g} Hz, the robot runs "
                        f"{robot.policy_rate_hz:g} Hz")
    if metadata.action_dim != len(robot.policy_joints):
        problems.append(f"{metadata.action_dim} actions for {len(robot.policy_joints)} policy joints")
    try:
        built = ObservationSpec.from_dict(metadata.observation).actor_dim
    except ObservationSpecError as exc:
        problems.append(f"its observation spec does not fit this code ({exc})")
    else:
        if built != metadata.obs_dim:
            problems.append(f"the network takes {metadata.obs_dim} observation values, its observation spec "
                            f"builds {built}")
    if problems:
        raise PolicyMismatchError(f"{where}: does not fit robot {robot.name} ({robot.directory}): "
                                  + "; ".join(problems))
