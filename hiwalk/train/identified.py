"""Training on identified motors (`hiwalk-train --identified FILE`): hiwalk-sysid's values become the centres
the motor randomisation draws around, and the config (so the run's config.yaml and the policy's record) holds
them as `randomization.identified`, MODEL.TERM -> value.

- armature, damping, friction loss: the model's nominal values of each motor model's joints; the draws scale
  (armature, damping) or add to (friction loss) them as they do robot.yaml's.
- gain: the PD gains' nominal scale; kp_scale and kd_scale draw around it.
- delay_s: the action latency range is shifted (its width kept, not below 0) to be centred on it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from hiwalk.robot import Robot
from hiwalk.train.config import ConfigError, TrainConfig, apply_overrides, control_timing

TERMS = ("armature", "damping", "frictionloss", "gain", "delay_s")


def read_identified(path: Path, robot: Robot) -> dict[str, float]:
    """MODEL.TERM -> value from an actuator file (identified.yaml); ConfigError in one line for a bad one or one
    identified on another robot description."""
    from hiwalk.mock.actuators import ActuatorFileError, ActuatorModel

    try:
        model = ActuatorModel.from_file(path, robot)
    except ActuatorFileError as exc:
        raise ConfigError(f"--identified {exc}") from None
    recorded = (model.identification or {}).get("description_hash")
    if recorded is not None and recorded != robot.description_hash:
        raise ConfigError(f"--identified {path}: identification.description_hash {recorded} is not this robot "
                          f"description's ({robot.description_hash})")
    centres = {}
    for i, joint in enumerate(robot.joints):
        name = joint.motor.model.name
        for term, source in zip(TERMS, ("armature", "damping", "frictionloss", "kp_scale", "delay_s"),
                                strict=True):
            centres.setdefault(f"{name}.{term}", float(model[source][i]))
    return centres


def with_identified(cfg: TrainConfig, centres: Mapping[str, float], robot: Robot) -> TrainConfig:
    """`cfg` with the centres recorded and its latency range centred on their mean delay."""
    timestep = control_timing(cfg.env, robot).physics_timestep
    delays = [v for k, v in centres.items() if k.endswith(".delay_s")]
    low, high = cfg.randomization.action_latency_physics_steps
    shift = round(float(np.mean(delays)) / timestep - (low + high) / 2) if delays else 0
    shifted = (max(0, low + shift), max(0, high + shift))
    cfg = apply_overrides(cfg, [f"randomization.action_latency_physics_steps=[{shifted[0]},{shifted[1]}]"])
    return dataclasses.replace(cfg, randomization=dataclasses.replace(cfg.randomization, identified=dict(centres)))


def apply_identified(model, robot: Robot, centres: Mapping[str, float]) -> None:
    """Write the centres into a compiled MjModel (hi.xml's joints and actuators) as its nominal motors."""
    if not centres:
        return
    import mujoco

    for joint in robot.joints:
        name = joint.motor.model.name
        dof = model.joint(joint.name).dofadr[0]
        model.dof_armature[dof] = centres[f"{name}.armature"]
        model.dof_damping[dof] = centres[f"{name}.damping"]
        model.dof_frictionloss[dof] = centres[f"{name}.frictionloss"]
        actuator = model.actuator(joint.name)
        gain = centres[f"{name}.gain"]
        actuator.gainprm[0] *= gain
        actuator.biasprm[1:3] *= gain
    mujoco.mj_setConst(model, mujoco.MjData(model))
