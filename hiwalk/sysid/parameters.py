"""What a fit identifies, as a term table: per motor model, each term a mujoco.sysid Parameter in units of its
own scale (so that the optimiser's steps and bounds mean the same to every term), with the spec modifier that
writes it into the model (the delay goes to the rollout instead).

    armature      M(q)_jj + armature                      the rotor's inertia at the joint   kg m^2
    damping       tau -= damping qdot                     viscous friction                   Nm s/rad
    frictionloss  |tau_friction| <= frictionloss          Coulomb friction (MuJoCo's)        Nm
    gain          tau = gain (kp (p* - p) - kd qdot)      the torque the motor really makes  (scale)
    delay         the target acts `delay` after the log's cycle: the loop's whole latency   s

The gain scales kp and kd together: a motor's torque constant error (the current it is told to make gives
another torque) does so; kp and kd errors of their own cannot be told from damping on a PD-held robot
(docs/sysid.md, observability).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import mujoco
import numpy as np
from mujoco import sysid

from hiwalk.robot import Joint, MotorSpec, Robot
from hiwalk.sysid.wire import wire_gains

Gains = Mapping[str, tuple[float, float]]  # joint -> (kp, kd) as the wire carries them
Modifier = Callable[[mujoco.MjSpec, list[Joint], float, Gains], None]


@dataclass(frozen=True)
class FitTerm:
    """One identified term: its scale (one fit unit in SI), bounds and start in fit units, where it goes."""

    name: str
    unit: str
    scale: Callable[[MotorSpec], float]
    bounds: tuple[float, float]
    start: Callable[[MotorSpec], float]  # in fit units
    modify: Modifier | None  # the SI value into the spec
    file_terms: tuple[str, ...]  # the actuator-file terms (hiwalk.mock.actuators) it gives


def _or(value: float, fallback: float) -> float:
    return value if value > 0 else fallback


def _joint_field(field: str) -> Modifier:
    def modify(spec: mujoco.MjSpec, joints: list[Joint], value: float, gains: Gains) -> None:
        for joint in joints:
            element = spec.joint(joint.name)
            if isinstance(getattr(element, field), np.ndarray):  # damping: the first of its coefficients
                getattr(element, field)[0] = value
            else:
                setattr(element, field, value)

    return modify


def _gain(spec: mujoco.MjSpec, joints: list[Joint], value: float, gains: Gains) -> None:
    """Scales the gains the wire carries (modifiers rewrite the same spec: set, never multiply)."""
    for joint in joints:
        actuator = spec.actuator(joint.name)
        kp, kd = gains[joint.name]
        actuator.gainprm[0] = value * kp
        actuator.biasprm[1], actuator.biasprm[2] = -value * kp, -value * kd


FIT_TERMS: tuple[FitTerm, ...] = (
    FitTerm("armature", "kg m^2", lambda m: _or(m.armature, 0.01), (0.05, 20.0), lambda m: 1.0,
            _joint_field("armature"), ("armature",)),
    FitTerm("damping", "Nm s/rad", lambda m: _or(m.damping, 0.1), (0.0, 20.0), lambda m: 1.0,
            _joint_field("damping"), ("damping",)),
    FitTerm("frictionloss", "Nm", lambda m: 0.1, (0.0, 30.0), lambda m: max(m.frictionloss / 0.1, 0.5),
            _joint_field("frictionloss"), ("frictionloss",)),
    FitTerm("gain", "", lambda m: 1.0, (0.5, 1.5), lambda m: 1.0, _gain, ("kp_scale", "kd_scale")),
    FitTerm("delay", "s", lambda m: 0.001, (0.0, 40.0), lambda m: 2.0, None, ("delay_s",)),
)
TERMS = {term.name: term for term in FIT_TERMS}


def parameter_name(model: str, term: str) -> str:
    """The Parameter's name: `5047_36/armature`."""
    return f"{model}/{term}"


def motor_groups(robot: Robot) -> dict[str, list[Joint]]:
    """The joints each motor model drives, the models sorted by name."""
    groups: dict[str, list[Joint]] = {}
    for joint in robot.joints:
        groups.setdefault(joint.motor.model.name, []).append(joint)
    return dict(sorted(groups.items()))


def fit_parameters(robot: Robot, terms: tuple[str, ...] = tuple(TERMS)) -> sysid.ParameterDict:
    """One Parameter per motor model and term, at its start; the terms not named are left at robot.yaml's."""
    params = sysid.ParameterDict()
    gains = {j.name: (float(kp), float(kd)) for j, kp, kd in zip(robot.joints, *wire_gains(robot), strict=True)}
    for model, joints in motor_groups(robot).items():
        motor = joints[0].motor.model
        for name in terms:
            term = TERMS[name]
            scale = term.scale(motor)

            def modifier(spec: mujoco.MjSpec, param: sysid.Parameter, term: FitTerm = term,
                         joints: list[Joint] = joints, scale: float = scale) -> None:
                if term.modify is not None:
                    term.modify(spec, joints, float(param.value[0]) * scale, gains)

            start = float(np.clip(term.start(motor), *term.bounds))
            params.add(sysid.Parameter(parameter_name(model, name), start, term.bounds[0], term.bounds[1],
                                       modifier=modifier))
    return params


def nominal(motor: MotorSpec) -> dict[str, float]:
    """robot.yaml's value of every term (SI): no gain error, no delay beyond the log's own."""
    return {"armature": motor.armature, "damping": motor.damping, "frictionloss": motor.frictionloss,
            "gain": 1.0, "delay": 0.0}


def nominal_vector(params: sysid.ParameterDict, robot: Robot) -> np.ndarray:
    """robot.yaml's motors in fit units, in the order of `params`."""
    values = []
    for model, joints in motor_groups(robot).items():
        motor = joints[0].motor.model
        values += [nominal(motor)[name] / TERMS[name].scale(motor) for name in TERMS
                   if parameter_name(model, name) in params]
    return np.array(values)


def si_values(params: sysid.ParameterDict, robot: Robot) -> dict[str, dict[str, float]]:
    """model -> term -> value in SI units (robot.yaml's where the term was not fitted)."""
    out: dict[str, dict[str, float]] = {}
    for model, joints in motor_groups(robot).items():
        motor = joints[0].motor.model
        out[model] = {}
        for name, term in TERMS.items():
            key = parameter_name(model, name)
            out[model][name] = (float(params[key].value[0]) * term.scale(motor) if key in params
                                else nominal(motor)[name])
    return out


def delays(params: sysid.ParameterDict, robot: Robot) -> np.ndarray:
    """Each joint's delay (s, model order) under these parameters."""
    values = si_values(params, robot)
    return np.array([values[j.motor.model.name]["delay"] for j in robot.joints])
