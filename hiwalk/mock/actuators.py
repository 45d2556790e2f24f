"""The mock's motor model: what each motor does beyond the firmware's PD law, read from a YAML file.

Training's motors are robot.yaml's motor models; the mock's may differ (`hiwalk-mock --actuators FILE`,
`hiwalk-deploy --mock --actuators FILE`): the hidden truth a system identification is tested against, and a
harder rehearsal for a policy. Every parameter is a term of MOTOR_TERMS (its default, its unit and the equation
it enters); a file gives any of them per motor model (`motors:`) and per joint (`joints:`, over the model's):

    motors:
      "5047_36": {armature: 0.02, damping: 0.15, frictionloss: 0.3, kp_scale: 0.9, kd_scale: 0.9, delay_s: 0.004}
    joints:
      l_knee: {frictionloss: 0.5}

A term left out keeps robot.yaml's value (the scales 1, no delay, no speed envelope). hiwalk-sysid's
identified.yaml is such a file: its `identification:` section (intervals, runs, description hash) is read by
hiwalk-sysid and hiwalk-train and passed over here. Armature, damping and friction loss are joint-space (MuJoCo's
dof_armature, dof_damping, dof_frictionloss of the motor's joint, as hi.xml has robot.yaml's); the rest act in
motor space, in the firmware.
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import Field, create_model

from hiwalk.hal.protocol import MotorCommand
from hiwalk.robot import MotorSpec, Robot
from hiwalk.schema import NonNegative, Positive, Record, read_yaml, validated


class ActuatorFileError(ValueError):
    """An actuator file that cannot be used; the message names the file and the field."""


@dataclass(frozen=True)
class MotorTerm:
    """One parameter of the motor model: its default from robot.yaml's motor model and the equation it enters."""

    name: str
    unit: str
    default: Callable[[MotorSpec], float]
    kind: Any  # the schema type a file's value must have (NonNegative, Positive)
    equation: str


MOTOR_TERMS: tuple[MotorTerm, ...] = (
    MotorTerm("armature", "kg m^2", lambda m: m.armature, NonNegative,
              "M(q)_jj + armature: the rotor's inertia seen at the joint"),
    MotorTerm("damping", "Nm s/rad", lambda m: m.damping, NonNegative,
              "tau_joint -= damping * qdot: viscous friction"),
    MotorTerm("frictionloss", "Nm", lambda m: m.frictionloss, NonNegative,
              "|tau_friction| <= frictionloss, opposing motion: Coulomb friction (MuJoCo's dry friction)"),
    MotorTerm("kp_scale", "", lambda m: 1.0, NonNegative,
              "tau = kp_scale kp (p* - p) + kd_scale kd (v* - v) + tau_ff: the gain the motor really applies"),
    MotorTerm("kd_scale", "", lambda m: 1.0, NonNegative, "see kp_scale"),
    MotorTerm("delay_s", "s", lambda m: 0.0, NonNegative,
              "a motor command acts this long after it arrives (to the nearest physics step)"),
    MotorTerm("torque_limit", "Nm", lambda m: m.torque_limit, Positive, "|tau| <= torque_limit"),
    MotorTerm("no_load_speed", "rad/s", lambda m: math.inf, Positive,
              "driving along its motion, tau <= torque_limit (1 - |v| / no_load_speed); braking, torque_limit"),
)
TERM_NAMES = tuple(term.name for term in MOTOR_TERMS)

_Terms = create_model("_Terms", __base__=Record,
                      **{term.name: (term.kind | None, None) for term in MOTOR_TERMS})  # type: ignore[call-overload]


class _ActuatorFile(Record):
    motors: dict[str, _Terms] = Field(default_factory=dict)  # type: ignore[valid-type]
    joints: dict[str, _Terms] = Field(default_factory=dict)  # type: ignore[valid-type]
    identification: dict[str, Any] | None = None  # what hiwalk-sysid records beside its values


@dataclass(frozen=True)
class ActuatorModel:
    """Every term's value per motor (index i = motor i = joint i, model order) and where they came from."""

    values: Mapping[str, np.ndarray]
    source: Path | None = None
    identification: Mapping[str, Any] | None = None

    @classmethod
    def defaults(cls, robot: Robot) -> ActuatorModel:
        """robot.yaml's motors: what training assumes."""
        return cls({term.name: np.array([term.default(j.motor.model) for j in robot.joints])
                    for term in MOTOR_TERMS})

    @classmethod
    def from_file(cls, path: str | Path, robot: Robot) -> ActuatorModel:
        """robot.yaml's values overridden by the file's, motor models first, then joints; ActuatorFileError in
        one line naming the file and field for a file that is not one."""
        path = Path(path)
        data = read_yaml(path, ActuatorFileError)
        if data is None:
            data = {}
        parsed = validated(_ActuatorFile, data, path, ActuatorFileError)
        unknown_models = sorted(set(parsed.motors) - set(robot.motor_models))
        if unknown_models:
            raise ActuatorFileError(f"{path}: motors.{unknown_models[0]}: unknown motor model (robot.yaml lists "
                                    f"{', '.join(sorted(robot.motor_models))})")
        unknown_joints = sorted(set(parsed.joints) - set(robot.joint_names))
        if unknown_joints:
            raise ActuatorFileError(f"{path}: joints.{unknown_joints[0]}: unknown joint (robot.yaml lists "
                                    f"{', '.join(robot.joint_names)})")
        values = {name: array.copy() for name, array in cls.defaults(robot).values.items()}
        for i, joint in enumerate(robot.joints):
            for given in (parsed.motors.get(joint.motor.model.name), parsed.joints.get(joint.name)):
                for name, value in (given.model_dump(exclude_none=True) if given is not None else {}).items():
                    values[name][i] = value
        return cls(values, path, parsed.identification)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.values[name]

    def apply_to_model(self, model: Any, dofs: np.ndarray) -> None:
        """Write the joint-space terms into a compiled MjModel at the joints' dofs (model order)."""
        model.dof_armature[dofs] = self.values["armature"]
        model.dof_damping[dofs] = self.values["damping"]
        model.dof_frictionloss[dofs] = self.values["frictionloss"]

    def describe(self, robot: Robot) -> str:
        """One line: the terms that differ from robot.yaml's, per joint where they differ."""
        nominal = ActuatorModel.defaults(robot)
        changed = [f"{name} {', '.join(f'{robot.joint_names[i]}={self.values[name][i]:g}' for i in idx)}"
                   for name in TERM_NAMES
                   if (idx := np.flatnonzero(~np.isclose(self.values[name], nominal.values[name]))).size]
        return "; ".join(changed) if changed else "robot.yaml's motor models"


class DelayLine:
    """Motor commands in transit: each acts `delay_s[i]` after it arrived, at the physics step nearest to that."""

    def __init__(self, delay_s: np.ndarray, physics_dt: float) -> None:
        self.delay_s, self._half_step = np.asarray(delay_s, dtype=float), 0.5 * physics_dt
        self._queue: list[tuple[float, int, int, MotorCommand]] = []
        self._order = itertools.count()

    def delays(self, i: int) -> bool:
        return bool(self.delay_s[i] > 0)

    def push(self, i: int, command: MotorCommand, now: float) -> None:
        heapq.heappush(self._queue, (now + float(self.delay_s[i]), next(self._order), i, command))

    def due(self, now: float) -> list[tuple[int, MotorCommand]]:
        """The commands that act from this step on, in the order they arrived."""
        out = []
        while self._queue and self._queue[0][0] <= now + self._half_step:
            _, _, i, command = heapq.heappop(self._queue)
            out.append((i, command))
        return out
