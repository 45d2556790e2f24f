"""robot.yaml's schema and reader: `read_robot` parses and validates a robot description into `Robot`.

Every other module gets joint order, limits, gains, CAN ids and the default pose from `Robot`. The file is
validated by a pydantic schema (`_RobotFile`: every field typed, every check across fields); a malformed file
raises `RobotConfigError` with one line naming the file and the field. Cross-checking the model files is
model_check.py's; `hiwalk.robot.load_robot` does both.
"""

from __future__ import annotations

import hashlib
import json
import re
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import AfterValidator, Field, Strict, field_validator, model_validator

from hiwalk.hal.protocol.tables import FIRMWARE_TABLES
from hiwalk.schema import (
    Finite,
    Integer,
    Name,
    NonNegative,
    Pair,
    Positive,
    Record,
    Vector3,
    invalid,
    read_yaml,
    validated,
)
from hiwalk.shipped import DEFAULT_ROBOT_DIR

# The motors' own watchdog: at least two of the loop's frames (it feeds every motor twice a 50 Hz period, 10 ms
# apart), at most a few periods of a walking Hi on a silent joint (at 30000 ms a knee silenced for 10.5 s caused
# no trip and the robot tipped over). The safety layer also needs one policy period below it (safety.py).
SAFE_COMMAND_TIMEOUT_MS = (20, 200)
MAX_POLICY_RATE_HZ = 1000.0  # a CAN-FD port carries at most about 1 kHz of state requests and commands
_DIGEST = re.compile(r"[0-9a-f]{64}")
Count = Annotated[int, Strict(), Field(ge=1)]
Firmware = Literal[tuple(FIRMWARE_TABLES)]  # type: ignore[valid-type]


class RobotConfigError(ValueError):
    """A robot description that cannot be used; the message names the file and the field."""


@dataclass(frozen=True)
class MotorSpec:
    name: str
    torque_limit: float
    velocity_limit: float
    armature: float
    damping: float
    frictionloss: float


@dataclass(frozen=True)
class Motor:
    port: str
    id: int
    model: MotorSpec
    direction: int
    zero_offset: float


@dataclass(frozen=True)
class Joint:
    name: str
    role: str
    policy_index: int | None
    axis: tuple[float, float, float]
    position_limits: tuple[float, float]
    velocity_limit: float
    effort_limit: float
    default_position: float
    kp: float
    kd: float
    motor: Motor


class ParallelAnkle(Record):
    pitch: Name
    roll: Name


class StanceBalance(Record):
    """The deploy's ankle balance while PD holds the robot on its feet (hiwalk/deploy/balance.py): each ankle's
    target moves by k_angle x the base's tilt + k_rate x its rate, at most max_offset_rad."""

    k_angle: Annotated[float, Strict(), Field(ge=0, le=2, allow_inf_nan=False)]  # rad per rad of tilt
    k_rate: Annotated[float, Strict(), Field(ge=0, le=0.2, allow_inf_nan=False)]  # rad per rad/s of tilt rate
    max_offset_rad: Annotated[float, Strict(), Field(gt=0, le=0.3, allow_inf_nan=False)]


class ImuConfig(Record):
    source: Literal["yesense", "can"]
    device: Name
    baud: Count


class CanConfig(Record):
    """The bus and the firmware table its motors speak, checked against what that table can carry."""

    firmware: Firmware
    fd: Annotated[bool, Strict()]
    bitrate: Count
    data_bitrate: Count
    ports: Annotated[tuple[Name, ...], Field(min_length=1)]
    # The wire carries 1..32767 ms (COMMAND_TIMEOUT_MS); safe is SAFE_COMMAND_TIMEOUT_MS: a longer one lets a
    # silent motor hold its last target for as long (the stale-motor trip waits for nearly the same time).
    command_timeout_ms: Annotated[int, Strict(), Field(ge=SAFE_COMMAND_TIMEOUT_MS[0], le=SAFE_COMMAND_TIMEOUT_MS[1])]

    @model_validator(mode="after")
    def _frames_fit(self) -> CanConfig:
        if FIRMWARE_TABLES[self.firmware].fd and not self.fd:
            raise invalid(f"firmware {self.firmware} speaks CAN-FD only (its MIT and state frames exceed 8 bytes): "
                          "expected true", "fd")
        return self


class Links(Record):
    base: Name
    imu: Name
    feet: Annotated[tuple[Name, ...], Field(min_length=2, max_length=2)]
    hands: Annotated[tuple[Name, ...], Field(min_length=2, max_length=2)]
    knees: Annotated[tuple[Name, ...], Field(min_length=2, max_length=2)]


@dataclass(frozen=True)
class Robot:
    """The validated description. `joints` are in model (MuJoCo qpos / URDF tree) order."""

    name: str
    directory: Path
    kinematics_path: Path
    mjcf_path: Path
    urdf_path: Path
    policy_rate_hz: float
    physics_timestep: float
    links: Links
    imu: ImuConfig
    can: CanConfig
    motor_models: dict[str, MotorSpec]
    parallel_ankles: tuple[ParallelAnkle, ...]
    joints: tuple[Joint, ...]
    command_limits: dict[str, tuple[float, float]]  # COMMAND_AXES -> what the operator allows
    policy_digests: tuple[str, ...] | None  # the network sha256 of each policy allowed here; None: any
    # Where a deploy session brings the robot to rest (joint name -> position); joints not named rest at their
    # default position. Not part of the description hash: no policy sees it.
    rest_pose: dict[str, float] = field(default_factory=dict)
    # The ankle balance of those PD-held states; None: PD alone. Not part of the description hash either.
    stance_balance: StanceBalance | None = None
    realtime_priority: int = 0  # the deploy loop's SCHED_FIFO priority; 0: none. Outside the hash too.

    @cached_property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @cached_property
    def policy_joints(self) -> tuple[Joint, ...]:
        """The joints the policy drives, in action order."""
        return tuple(sorted((j for j in self.joints if j.role == "policy"), key=lambda j: j.policy_index))

    @cached_property
    def policy_joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.policy_joints)

    @cached_property
    def policy_to_model(self) -> np.ndarray:
        """Model-order index of each policy joint: `q_model[policy_to_model] == q_policy`."""
        return np.array([self.joint_names.index(j.name) for j in self.policy_joints])

    @property
    def decimation(self) -> int:
        """Physics steps per policy step."""
        return round(1.0 / (self.policy_rate_hz * self.physics_timestep))

    def array(self, name: str, joints: tuple[Joint, ...] | None = None) -> np.ndarray:
        """A per-joint field as a float array, e.g. `robot.array("kp", robot.policy_joints)`."""
        return np.array([getattr(j, name) for j in (self.joints if joints is None else joints)], dtype=float)

    def rest_position(self) -> np.ndarray:
        """The rest pose in model order."""
        return np.array([self.rest_pose.get(j.name, j.default_position) for j in self.joints])

    @cached_property
    def description_hash(self) -> str:
        """Hash of what a trained policy depends on: joint order, defaults, gains, limits, rate, kinematics.

        CAN ids, ports and IMU device are left out on purpose: rewiring the bus does not invalidate a policy.
        """
        payload = {
            "name": self.name,
            "policy_rate_hz": self.policy_rate_hz,
            "joints": [
                [
                    j.name,
                    j.role,
                    j.policy_index,
                    j.axis,
                    j.position_limits,
                    j.velocity_limit,
                    j.effort_limit,
                    j.default_position,
                    j.kp,
                    j.kd,
                ]
                for j in self.joints
            ],
            "kinematics_sha256": hashlib.sha256(self.kinematics_path.read_bytes()).hexdigest(),
        }
        return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:16]


# robot.yaml's schema: the sections above that are file sections as they are, and these.


class _Control(Record):
    policy_rate_hz: Annotated[Positive, Field(le=MAX_POLICY_RATE_HZ)]
    physics_timestep: Positive
    # SCHED_FIFO priority of the deploy loop (hiwalk/deploy/realtime.py); 0: the default scheduler. Under the
    # kernel's own threads at 99 (and the CAN interrupts' threads at 50 under PREEMPT_RT: see docs/deploy.md).
    realtime_priority: Annotated[int, Strict(), Field(ge=0, le=98)] = 0

    @model_validator(mode="after")
    def _whole_steps(self) -> _Control:
        steps = 1.0 / (self.policy_rate_hz * self.physics_timestep)
        if abs(steps - round(steps)) > 1e-6:
            raise invalid(f"expected a whole number of physics steps per policy step, got {steps:.3f}",
                          "physics_timestep")
        return self


class _MotorModelEntry(Record):
    torque_limit: Positive
    velocity_limit: Positive
    armature: NonNegative
    damping: NonNegative
    frictionloss: NonNegative


def _sign(direction: int) -> int:
    if direction not in (-1, 1):
        raise ValueError(f"expected 1 or -1, got {direction}")
    return direction


class _MotorEntry(Record):
    port: Name
    id: Annotated[int, Strict(), Field(ge=1, le=126)]
    model: Name  # a key of motor_models
    direction: Annotated[Integer, AfterValidator(_sign)]
    zero_offset: Finite


class _JointEntry(Record):
    name: Name
    role: Literal["policy", "held"]
    policy_index: Annotated[int, Strict(), Field(ge=0)] | None = None
    axis: Vector3
    position_limits: Pair
    velocity_limit: Positive
    effort_limit: Positive
    default_position: Finite
    # A joint without stiffness or damping is not held: the robot folds at it, or PD oscillates.
    kp: Positive
    kd: Positive
    motor: _MotorEntry

    @model_validator(mode="after")
    def _consistent(self) -> _JointEntry:
        if self.role == "policy" and self.policy_index is None:
            raise invalid("missing required field", "policy_index")
        if self.role == "held" and self.policy_index is not None:
            raise invalid("a held joint has no policy_index", "policy_index")
        if abs(np.linalg.norm(self.axis) - 1.0) > 1e-6:
            raise invalid(f"expected a unit vector, got {list(self.axis)}", "axis")
        lower, upper = self.position_limits
        if lower > upper:
            raise invalid(f"lower limit {lower} > upper limit {upper}", "position_limits")
        if lower == upper:
            raise invalid(f"an empty range [{lower}, {upper}]: the joint could not move", "position_limits")
        if not lower <= self.default_position <= upper:
            raise invalid(f"{self.default_position} is outside position_limits [{lower}, {upper}]",
                          "default_position")
        return self


def _stoppable(limits: tuple[float, ...]) -> tuple[float, ...]:
    low, high = limits
    # A stop is a zero command: it must be one the robot may be given.
    if not low <= 0.0 <= high or low == high:
        raise ValueError(f"expected [low, high] with low <= 0 <= high and low < high, got [{low}, {high}]")
    return limits


class _CommandLimits(Record):
    """What the operator allows the robot to be asked for, per velocity command axis."""

    lin_vel_x: Annotated[Pair, AfterValidator(_stoppable)]  # m/s
    lin_vel_y: Annotated[Pair, AfterValidator(_stoppable)]  # m/s
    ang_vel_z: Annotated[Pair, AfterValidator(_stoppable)]  # rad/s


COMMAND_AXES = tuple(_CommandLimits.model_fields)  # vx, vy (m/s), wz (rad/s): a velocity command's order


def _sha256(digest: str) -> str:
    if not _DIGEST.fullmatch(digest):
        raise ValueError(f"expected a sha256 in 64 lowercase hex digits (hiwalk-deploy prints it), got {digest!r}")
    return digest


class _RobotFile(Record):
    name: Name
    kinematics: Name
    mjcf: Name
    urdf: Name
    control: _Control
    links: Links
    imu: ImuConfig
    can: CanConfig
    motor_models: Annotated[dict[Name, _MotorModelEntry], Field(min_length=1)]
    joints: Annotated[tuple[_JointEntry, ...], Field(min_length=1)]
    parallel_ankles: tuple[ParallelAnkle, ...]
    command_limits: _CommandLimits
    policy_digests: tuple[Annotated[str, Strict(), AfterValidator(_sha256)], ...] | None = None  # None: no pin
    rest_pose: dict[Name, Finite] = Field(default_factory=dict)
    stance_balance: StanceBalance | None = None
    realtime_priority: int = 0  # the deploy loop's SCHED_FIFO priority; 0: none. Outside the hash too.

    @field_validator("policy_digests")
    @classmethod
    def _pins_something(cls, digests: tuple[str, ...] | None) -> tuple[str, ...] | None:
        if not digests:  # None here was written (`policy_digests:`), not left out: no pin is no field
            raise ValueError("expected at least one sha256 (leave the field out to allow any policy)")
        return digests

    @model_validator(mode="after")
    def _wiring(self) -> _RobotFile:
        used: dict[tuple[str, int], str] = {}
        for i, joint in enumerate(self.joints):
            motor = joint.motor
            if any(other.name == joint.name for other in self.joints[:i]):
                raise invalid(f"duplicate joint name {joint.name!r}", "joints", i, "name")
            if motor.port not in self.can.ports:
                raise invalid(f"unknown port {motor.port!r} (can.ports lists {', '.join(sorted(self.can.ports))})",
                              "joints", i, "motor", "port")
            if (motor.port, motor.id) in used:
                raise invalid(f"CAN id {motor.id} on {motor.port} is already used by {used[motor.port, motor.id]}",
                              "joints", i, "motor", "id")
            used[motor.port, motor.id] = joint.name
            if motor.model not in self.motor_models:
                raise invalid(f"unknown motor model {motor.model!r} (motor_models lists "
                              f"{', '.join(self.motor_models)})", "joints", i, "motor", "model")
        indices = sorted(j.policy_index for j in self.joints if j.policy_index is not None)
        if indices != list(range(len(indices))):
            raise invalid(f"policy_index values must be 0..{len(indices) - 1} each once, got {indices}", "joints")
        self._check_ankles()
        if self.stance_balance is not None and not self.parallel_ankles:
            raise invalid("the balance moves the ankles: expected parallel_ankles to name them", "stance_balance")
        joints = {j.name: j for j in self.joints}
        for name, position in self.rest_pose.items():
            if name not in joints:
                raise invalid("unknown joint", "rest_pose", name)
            lower, upper = joints[name].position_limits
            if not lower <= position <= upper:
                raise invalid(f"{position} is outside {name}'s position_limits [{lower}, {upper}]", "rest_pose", name)
        return self

    def _check_ankles(self) -> None:
        joints = {j.name: j for j in self.joints}
        linked: set[str] = set()
        for i, ankle in enumerate(self.parallel_ankles):
            for key in ("pitch", "roll"):
                name = getattr(ankle, key)
                if name not in joints:
                    raise invalid(f"unknown joint {name!r}", "parallel_ankles", i, key)
                if name in linked:
                    raise invalid(f"joint {name!r} is already in a parallel ankle", "parallel_ankles", i, key)
                linked.add(name)
            pitch, roll = joints[ankle.pitch], joints[ankle.roll]
            if pitch.motor.port != roll.motor.port:
                raise invalid("both motors of a parallel ankle must be on one CAN port", "parallel_ankles", i)
            # Equal motor gains give a diagonal joint stiffness only when pitch and roll ask for the same gains.
            if (pitch.kp, pitch.kd) != (roll.kp, roll.kd):
                raise invalid(f"pitch and roll need equal kp and kd (got {pitch.kp}/{pitch.kd} and "
                              f"{roll.kp}/{roll.kd}): the linkage couples them", "parallel_ankles", i)


def read_robot(directory: str | Path = DEFAULT_ROBOT_DIR) -> Robot:
    """Read `<directory>/robot.yaml` and validate every field (the model files are model_check.py's)."""
    directory = Path(directory)
    path = directory / "robot.yaml"
    if not path.is_file():
        raise RobotConfigError(f"{path}: no such file (expected a robot description directory)")
    file = validated(_RobotFile, read_yaml(path, RobotConfigError), path, RobotConfigError, name_key="name")
    robot = _robot(file, directory)
    if not robot.kinematics_path.is_file():
        raise RobotConfigError(f"{path}: kinematics: file {robot.kinematics_path} does not exist")
    return robot


def _robot(file: _RobotFile, directory: Path) -> Robot:
    models = {name: MotorSpec(name, **entry.model_dump()) for name, entry in file.motor_models.items()}
    joints = tuple(
        Joint(**entry.model_dump(exclude={"motor"}),
              motor=Motor(**entry.motor.model_dump(exclude={"model"}), model=models[entry.motor.model]))
        for entry in file.joints
    )
    return Robot(
        name=file.name,
        directory=directory,
        kinematics_path=directory / file.kinematics,
        mjcf_path=directory / file.mjcf,
        urdf_path=directory / file.urdf,
        policy_rate_hz=file.control.policy_rate_hz,
        physics_timestep=file.control.physics_timestep,
        realtime_priority=file.control.realtime_priority,
        links=file.links,
        imu=file.imu,
        can=file.can,
        motor_models=models,
        parallel_ankles=file.parallel_ankles,
        joints=joints,
        command_limits={axis: getattr(file.command_limits, axis) for axis in COMMAND_AXES},
        policy_digests=file.policy_digests,
        rest_pose=dict(file.rest_pose),
        stance_balance=file.stance_balance,
    )
