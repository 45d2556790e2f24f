"""A new run whose actor starts from a policy file (`hiwalk-train --init-policy FILE.onnx`): fine-tuning a
policy whose training checkpoint is gone, e.g. the shipped one on identified motors.

The file's record must be for this run: the robot description hash, the observation layout (terms, frames,
scales) and the network (family, mirror, normaliser, recurrent state size, MLP widths, activation) must be the
config's, else ConfigError names the file and the first difference. The weights come from the graph's
initializers (`onnx`), named as rsl-rl's actor names them; torch's exporter reorders the recurrent gates
(LSTM i f g o -> ONNX i o f c, GRU r z n -> z r n) and folds the normaliser's epsilon into its std, and both
are undone here. Loading then runs the file and the loaded actor side by side on a random observation
sequence with its recurrent state (hiwalk.train.export.check_parity): what trains is what the file computes.

The file has no critic and no action noise: the critic starts fresh and learns alone first
(`init.critic_warmup_iterations`, hiwalk.train.critic_warmup), and the noise starts at `init.noise_std`. The
normaliser keeps the file's statistics and counts them as the file's `env_steps` samples, so fine-tuning moves
it as slowly as training would have gone on moving it.
"""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hiwalk.policy import PolicyFileError
from hiwalk.policy_file import PolicyMetadata, read_policy_file
from hiwalk.robot import Robot
from hiwalk.train.config import ConfigError, TrainConfig, plain_data

if TYPE_CHECKING:
    import onnx
    from rsl_rl.models import MLPModel

RECURRENT_OPS = {"lstm": "LSTM", "gru": "GRU"}
# torch's gate blocks, in the order the ONNX operator holds them: torch block k is ONNX block GATES[k]
GATES = {"LSTM": (0, 2, 3, 1), "GRU": (1, 0, 2)}
ACTIVATION_OPS = {"elu": "Elu", "relu": "Relu", "tanh": "Tanh", "selu": "Selu", "lrelu": "LeakyRelu",
                  "sigmoid": "Sigmoid"}
MEAN = "obs_normalizer._mean"
MIRROR_INDEX = "obs_mirror_index"


@dataclasses.dataclass(frozen=True)
class InitPolicy:
    """A policy file checked against a run's config, and its actor weights under rsl-rl's state-dict names."""

    path: Path
    sha256: str
    metadata: PolicyMetadata
    weights: dict[str, np.ndarray]


def read_init_policy(path: Path, cfg: TrainConfig, robot: Robot) -> InitPolicy:
    """The file's actor weights, or ConfigError `--init-policy FILE: what differs` (no torch needed)."""
    where = f"--init-policy {path}"
    try:
        file = read_policy_file(path)
    except PolicyFileError as exc:
        raise ConfigError(f"--init-policy {exc}") from None
    import onnx

    record = file.metadata
    _check_record(record, cfg, robot, where)
    weights = _actor_weights(onnx.load_model_from_string(file.data), cfg, where)
    return InitPolicy(Path(path), hashlib.sha256(file.data).hexdigest(), record, weights)


def with_init_policy(cfg: TrainConfig, init: InitPolicy) -> TrainConfig:
    """`cfg` recording the file and its digest (config.yaml; the exported policy's record)."""
    return dataclasses.replace(cfg, init=dataclasses.replace(cfg.init, policy=str(init.path),
                                                             policy_sha256=init.sha256))


def load_actor(actor: MLPModel, init: InitPolicy, noise_std: float) -> float:
    """Put the file's weights into `actor`, its action noise at `noise_std`; returns the largest difference of
    the loaded actor's actions from the file's (ConfigError above the export's tolerance)."""
    import torch

    from hiwalk.train.export import ExportParityError, check_parity

    state = actor.state_dict()
    for name, value in init.weights.items():
        if name not in state or tuple(state[name].shape) != value.shape:
            raise ConfigError(f"--init-policy {init.path}: {name} {value.shape} does not fit the actor "
                              f"({tuple(state[name].shape) if name in state else 'no such tensor'})")
        state[name] = torch.as_tensor(value.copy(), dtype=state[name].dtype)
    if "obs_normalizer.count" in state:
        state["obs_normalizer.count"] = torch.tensor(max(init.metadata.env_steps, 1), dtype=torch.long)
    if "distribution.std_param" in state:
        state["distribution.std_param"] = torch.full_like(state["distribution.std_param"], noise_std)
    actor.load_state_dict(state)
    try:
        return check_parity(actor, init.path)
    except ExportParityError as exc:
        raise ConfigError(f"--init-policy {exc}") from None


def _check_record(record: PolicyMetadata, cfg: TrainConfig, robot: Robot, where: str) -> None:
    if record.description_hash != robot.description_hash:
        raise ConfigError(f"{where}: trained for robot description {record.description_hash}, this one is "
                          f"{robot.description_hash}")
    if tuple(record.joint_names) != tuple(robot.policy_joint_names):
        raise ConfigError(f"{where}: joint_names {list(record.joint_names)} are not this robot's policy joints "
                          f"{list(robot.policy_joint_names)}")
    if record.arch != cfg.model.arch:
        raise ConfigError(f"{where}: a {record.arch} policy, the config's model.arch is {cfg.model.arch}")
    if cfg.model.arch not in RECURRENT_OPS:
        raise ConfigError(f"{where}: loading an actor supports {', '.join(RECURRENT_OPS)}, not {record.arch}")
    ours = cfg.observation.to_dict()
    for name in ("layout", "actor_frames", "actor_terms", "scales"):
        theirs, wanted = record.observation[name], ours[name]  # type: ignore[literal-required]
        if plain_data(theirs) != plain_data(wanted):
            raise ConfigError(f"{where}: observation.{name} {plain_data(theirs)} differs from the config's "
                              f"{plain_data(wanted)}")
    if record.obs_dim != cfg.observation.actor_dim:
        raise ConfigError(f"{where}: obs_dim {record.obs_dim}, the config's layout gives {cfg.observation.actor_dim}")




def _actor_weights(model: onnx.ModelProto, cfg: TrainConfig, where: str) -> dict[str, np.ndarray]:
    """rsl-rl state-dict name -> array, checked against the config's network."""
    from onnx import numpy_helper

    graph = model.graph
    tensors = {t.name: numpy_helper.to_array(t) for t in graph.initializer}
    nodes = list(graph.node)
    weights: dict[str, np.ndarray] = {}

    mirrored = MIRROR_INDEX in tensors
    if mirrored != cfg.model.mirror:
        raise ConfigError(f"{where}: model.mirror {str(mirrored).lower()} in the file, "
                          f"{str(cfg.model.mirror).lower()} in the config")
    normalised = MEAN in tensors
    if normalised != cfg.model.obs_normalization:
        raise ConfigError(f"{where}: model.obs_normalization {str(normalised).lower()} in the file, "
                          f"{str(cfg.model.obs_normalization).lower()} in the config")
    if normalised:
        weights.update(_normaliser(nodes, tensors, where))

    op = RECURRENT_OPS[cfg.model.arch]
    cells = [node for node in nodes if node.op_type == op]
    if len(cells) != 1:
        raise ConfigError(f"{where}: expected one {op} node, the graph has {len(cells)}")
    cell = cells[0]
    w, r, b = (tensors.get(name) for name in cell.input[1:4])
    if w is None or r is None or b is None:
        raise ConfigError(f"{where}: the {op} node's weights are not initializers")
    hidden = r.shape[-1]
    if hidden != cfg.model.rnn_hidden_dim or w.shape[-1] != cfg.observation.actor_dim:
        raise ConfigError(f"{where}: {op} of {w.shape[-1]} inputs and {hidden} states in the file, "
                          f"{cfg.observation.actor_dim} and {cfg.model.rnn_hidden_dim} in the config "
                          "(observation layout, model.rnn_hidden_dim)")
    order = GATES[op]
    weights["rnn.rnn.weight_ih_l0"] = _torch_gates(w[0], order)
    weights["rnn.rnn.weight_hh_l0"] = _torch_gates(r[0], order)
    bias_ih, bias_hh = np.split(b[0], 2)
    weights["rnn.rnn.bias_ih_l0"] = _torch_gates(bias_ih, order)
    weights["rnn.rnn.bias_hh_l0"] = _torch_gates(bias_hh, order)

    layers = sorted({int(name.split(".")[1]) for name in tensors if name.startswith("mlp.")})
    widths = [int(tensors[f"mlp.{i}.weight"].shape[0]) for i in layers]
    if widths[:-1] != list(cfg.model.actor_hidden_dims):
        raise ConfigError(f"{where}: actor MLP widths {widths[:-1]}, the config's model.actor_hidden_dims is "
                          f"{list(cfg.model.actor_hidden_dims)}")
    for i in layers:
        weights[f"mlp.{i}.weight"] = tensors[f"mlp.{i}.weight"]
        weights[f"mlp.{i}.bias"] = tensors[f"mlp.{i}.bias"]
    activations = {node.op_type for node in nodes if node.op_type in ACTIVATION_OPS.values()}
    wanted = {ACTIVATION_OPS[cfg.model.activation]} if cfg.model.activation in ACTIVATION_OPS else set()
    if activations != wanted:
        raise ConfigError(f"{where}: activations {sorted(activations) or 'none'}, the config's model.activation "
                          f"is {cfg.model.activation}")
    return weights


def _normaliser(nodes: list, tensors: dict[str, np.ndarray], where: str) -> dict[str, np.ndarray]:
    """The normaliser's mean and std: (x - mean) / (std + eps) exported as Sub(mean) then Div(std + eps)."""
    from rsl_rl.modules import EmpiricalNormalization

    subtracted = {out for node in nodes if node.op_type == "Sub" and MEAN in node.input for out in node.output}
    divisors = [node.input[1] for node in nodes if node.op_type == "Div" and node.input[0] in subtracted]
    if len(divisors) != 1 or divisors[0] not in tensors:
        raise ConfigError(f"{where}: the observation normaliser's std is not one initializer after its mean")
    eps = EmpiricalNormalization(1).eps
    std = tensors[divisors[0]] - np.float32(eps)
    return {MEAN: tensors[MEAN], "obs_normalizer._std": std, "obs_normalizer._var": np.square(std)}


def _torch_gates(value: np.ndarray, order: tuple[int, ...]) -> np.ndarray:
    blocks = np.split(value, len(order), axis=0)
    return np.ascontiguousarray(np.concatenate([blocks[k] for k in order], axis=0))
