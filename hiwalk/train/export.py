"""Export a trained actor to one self-describing ONNX file, and prove the file computes what torch computes.

The graph comes from rsl-rl's own export wrappers (`model.as_onnx()`: observation normaliser, recurrent
cell, MLP head, deterministic output), written with torch's TorchScript exporter (`dynamo=False`: one file,
no side `.onnx.data`, and 0.05 s instead of 2 s, which matters at every checkpoint). The batch axis is left
dynamic so evaluation can run many robots through one session. The metadata record (`hiwalk.policy_file`)
binds the file to the robot description it was trained for, says what evaluation rebuilds the training
environment from (command ranges, gait joints, randomisation ranges) and carries the digest of the network
written.

    hiwalk-export runs/NAME [--checkpoint model_500.pt] [--output policy.onnx]
"""

from __future__ import annotations

import os
import warnings
from dataclasses import asdict, is_dataclass
from pathlib import Path
from typing import Any

import numpy as np
import onnx
import torch
from rsl_rl.models import MLPModel
from rsl_rl.runners import OnPolicyRunner
from rsl_rl.utils import resolve_class
from tensordict import TensorDict

from hiwalk.policy import ACTIONS_OUTPUT, OBS_INPUT, OnnxPolicy
from hiwalk.policy_file import PolicyMetadata, stamp
from hiwalk.robot import Robot
from hiwalk.train.config import TrainConfig, control_timing, preset
from hiwalk.train.models import configured_model_cfgs

OPSET = 18
PARITY_TOLERANCE = 1e-5


class ExportParityError(RuntimeError):
    """The ONNX file does not reproduce the torch actor."""


def export_policy(
    source: OnPolicyRunner | MLPModel,
    cfg: TrainConfig,
    robot: Robot,
    path: str | Path,
    *,
    iteration: int = 0,
    env_steps: int = 0,
    check: bool = True,
) -> PolicyMetadata:
    """Write the actor of `source` (a runner or its actor model) to `path`; check parity unless told not to.

    `cfg` is the TrainConfig the actor was trained with: it supplies the observation spec, action scaling,
    gait cycle, command ranges and architecture recorded in the metadata. The file appears atomically.
    """
    actor = source.alg.get_policy() if isinstance(source, OnPolicyRunner) else source
    record = policy_record(cfg, robot, obs_dim=actor.obs_dim, iteration=iteration, env_steps=env_steps)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # the process's own side file: two evaluations exporting one checkpoint at once must not share one
    partial = path.with_name(f".{path.name}.{os.getpid()}.partial")
    try:
        metadata = write_onnx(actor, partial, record)
        if check:
            check_parity(actor, partial)
        os.replace(partial, path)
    finally:
        partial.unlink(missing_ok=True)
    return metadata


def policy_record(
    cfg: TrainConfig, robot: Robot, *, obs_dim: int, iteration: int, env_steps: int
) -> dict[str, Any]:
    """The metadata record (PolicyMetadata's fields) but the network digest, which `stamp` adds."""
    joints = robot.policy_joints
    return {
        "robot_name": robot.name,
        "description_hash": robot.description_hash,
        "joint_names": robot.policy_joint_names,
        "policy_rate_hz": control_timing(cfg.env, robot).policy_rate_hz,  # the rate it learned at
        "observation": cfg.observation.to_dict(),
        "obs_dim": obs_dim,
        "action_dim": len(joints),
        "action_scale": float(cfg.env.action_scale),
        "action_clip": float(cfg.env.action_clip),
        "default_joint_pos": robot.array("default_position", joints).tolist(),
        "kp": robot.array("kp", joints).tolist(),
        "kd": robot.array("kd", joints).tolist(),
        "cycle_time": float(cfg.gait.cycle_time),
        "commands": _plain(cfg.commands),
        "gait": {"left_leg": list(cfg.gait.left_leg), "right_leg": list(cfg.gait.right_leg),
                 "arms": list(cfg.gait.arms), "standing_clock": cfg.gait.standing_clock},
        "randomization": _plain(cfg.randomization),
        "arch": cfg.model.arch,
        "iteration": iteration,
        "env_steps": env_steps,
        **({"init_policy_sha256": cfg.init.policy_sha256} if cfg.init.policy_sha256 else {}),
    }


def _plain(value: Any) -> Any:
    """A config section as JSON-ready data (tuples become lists)."""
    if is_dataclass(value):
        value = asdict(value)  # type: ignore[arg-type]
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def write_onnx(actor: MLPModel, path: Path, record: dict[str, Any]) -> PolicyMetadata:
    """The deterministic actor as ONNX: obs[, h_in, c_in] -> actions[, h_out, c_out], stamped with `record`
    and the digest of the network written.

    States are (layers, batch, hidden), as torch's LSTM/GRU keep them.
    """
    wrapper = actor.as_onnx()
    wrapper.to("cpu").eval()
    inputs, outputs = list(wrapper.input_names), list(wrapper.output_names)
    if (inputs[0], outputs[0]) != (OBS_INPUT, ACTIONS_OUTPUT):
        raise ValueError(f"{type(actor).__name__}: expected an ONNX wrapper with {OBS_INPUT!r} -> "
                         f"{ACTIONS_OUTPUT!r} first, got {inputs} -> {outputs}")
    dynamic_axes = {OBS_INPUT: {0: "batch"}, ACTIONS_OUTPUT: {0: "batch"}}
    dynamic_axes.update({name: {1: "batch"} for name in inputs[1:] + outputs[1:]})
    with warnings.catch_warnings():
        # The legacy exporter announces its deprecation, tracer notes and the LSTM batch caveat that explicit
        # state inputs answer; parity below is the real check.
        warnings.simplefilter("ignore")
        torch.onnx.export(wrapper, wrapper.get_dummy_inputs(), str(path), dynamo=False, opset_version=OPSET,
                          input_names=inputs, output_names=outputs, dynamic_axes=dynamic_axes)
    model = onnx.load(str(path))
    model.producer_name = "hiwalk"
    model.doc_string = (f"hiwalk {record['arch']} policy for {record['robot_name']} "
                        f"(description {record['description_hash']}), iteration {record['iteration']}")
    metadata = stamp(model, record, path)
    onnx.save(model, str(path))
    return metadata


def check_parity(
    actor: MLPModel, path: str | Path, *, steps: int = 24, batch: int = 3, seed: int = 0
) -> float:
    """Run random observation sequences through the torch actor and the ONNX file; return the max abs error.

    Recurrent state is carried across steps on both sides, so a wrong state wiring shows up after the first
    step. Raises ExportParityError above PARITY_TOLERANCE.
    """
    if len(actor.obs_groups) != 1:
        raise ValueError(f"parity check needs an actor on one observation group, got {actor.obs_groups}")
    group = actor.obs_groups[0]
    device = next(actor.parameters()).device
    policy = OnnxPolicy(path, batch_size=batch)
    generator = torch.Generator().manual_seed(seed)
    # The live actor carries one rollout hidden state per training env: set it aside and put it back.
    rollout_state, was_training = actor.get_hidden_state(), actor.training
    actor.eval()
    actor.reset()
    worst = 0.0
    try:
        with torch.inference_mode():
            for _ in range(steps):
                obs = torch.randn(batch, actor.obs_dim, generator=generator)
                expected = actor(TensorDict({group: obs.to(device)}, batch_size=[batch])).cpu().numpy()
                worst = max(worst, float(np.abs(policy(obs.numpy()) - expected).max()))
    finally:
        actor.reset(hidden_state=rollout_state)
        actor.train(was_training)
    if not worst <= PARITY_TOLERANCE:
        raise ExportParityError(f"{path}: ONNX differs from the torch actor by {worst:.3g} "
                                f"(tolerance {PARITY_TOLERANCE:g})")
    return worst


def export_untrained_lstm(robot: Robot, path: str | Path, seed: int = 0) -> Path:
    """An untrained LSTM actor of the `default` preset, exported as training exports it: a real policy's
    shapes, metadata and inference cost, for wiring, testing and timing the deploy stack."""
    cfg = preset("default")
    actor_class, actor_cfg = resolve_class(configured_model_cfgs(cfg, robot)[0])
    torch.manual_seed(seed)
    obs = TensorDict({"policy": torch.zeros(1, cfg.observation.actor_dim)}, batch_size=[1])
    actor = actor_class(obs, {"actor": ["policy"]}, "actor", len(robot.policy_joints), **actor_cfg)
    export_policy(actor, cfg, robot, path)
    return Path(path)
