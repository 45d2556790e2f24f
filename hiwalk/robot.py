"""The robot description: `robot.yaml` read, validated and cross-checked against the model files.

Every other module gets joint order, limits, gains, CAN ids and the default pose from `Robot`.
A malformed file raises `RobotConfigError` with one line naming the file and the field.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from hiwalk.hal.protocol import COMMAND_TIMEOUT_MS, FIRMWARE_TABLES
from hiwalk.robot_error import RobotConfigError
from hiwalk.shipped import ROBOT_CONFIGS

DEFAULT_ROBOT_DIR = ROBOT_CONFIGS / "hi"
ROLES = ("policy", "held")
IMU_SOURCES = ("yesense", "can")
COMMAND_AXES = ("lin_vel_x", "lin_vel_y", "ang_vel_z")  # vx, vy (m/s), wz (rad/s): a velocity command's order
_DIGEST = re.compile(r"[0-9a-f]{64}")
MAX_POLICY_RATE_HZ = 1000.0  # a CAN-FD port carries at most about 1 kHz of state requests and commands


@dataclass(frozen=True)
class MotorModel:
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
    model: MotorModel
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


@dataclass(frozen=True)
class ParallelAnkle:
    pitch: str
    roll: str


@dataclass(frozen=True)
class ImuConfig:
    source: str
    device: str
    baud: int


@dataclass(frozen=True)
class CanConfig:
    firmware: str
    fd: bool
    bitrate: int
    data_bitrate: int
    ports: tuple[str, ...]
    command_timeout_ms: int


@dataclass(frozen=True)
class Links:
    base: str
    imu: str
    feet: tuple[str, str]
    hands: tuple[str, str]
    knees: tuple[str, str]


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
    motor_models: dict[str, MotorModel]
    parallel_ankles: tuple[ParallelAnkle, ...]
    joints: tuple[Joint, ...]
    command_limits: dict[str, tuple[float, float]]  # COMMAND_AXES -> what the operator allows
    policy_digests: tuple[str, ...] | None  # the network sha256 of each policy allowed here; None: any
    # Where a deploy session brings the robot to rest (joint name -> position); joints not named rest at their
    # default position. Not part of the description hash: no policy sees it.
    rest_pose: dict[str, float] = field(default_factory=dict)

    @cached_property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @cached_property
    def policy_joints(self) -> tuple[Joint, ...]:
        """The joints the policy drives, in action order."""
        return tuple(sorted((j for j in self.joints if j.role == "policy"), key=lambda j: j.policy_index))

    @cached_property
    def held_joints(self) -> tuple[Joint, ...]:
        return tuple(j for j in self.joints if j.role == "held")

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


class _UniqueKeyLoader(yaml.SafeLoader):
    """YAML's safe loader, refusing a key given twice in one mapping (plain YAML keeps the last silently)."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None, f"key {key!r} given twice in one mapping", key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


class _Reader:
    """Typed access to a YAML mapping that reports errors as `file: path.to.field: problem`."""

    def __init__(self, file: Path, data: Any, path: str = "") -> None:
        self.file, self.data, self.path = file, data, path

    def error(self, message: str, key: str | None = None) -> RobotConfigError:
        where = self._join(key) if key is not None else self.path or "<top level>"
        return RobotConfigError(f"{self.file}: {where}: {message}")

    def _join(self, key: str | int) -> str:
        if isinstance(key, int):
            return f"{self.path}[{key}]"
        return f"{self.path}.{key}" if self.path else key

    def child(self, key: str | int, data: Any) -> _Reader:
        return _Reader(self.file, data, self._join(key))

    def mapping(self, allowed: set[str]) -> None:
        if not isinstance(self.data, dict):
            raise self.error(f"expected a mapping, got {type(self.data).__name__}")
        unknown = sorted(set(self.data) - allowed)
        if unknown:
            raise self.error(f"unknown field {unknown[0]!r} (expected one of {', '.join(sorted(allowed))})")

    def get(self, key: str) -> Any:
        if not isinstance(self.data, dict) or key not in self.data:
            raise self.error("missing required field", key)
        return self.data[key]

    def sub(self, key: str) -> _Reader:
        return self.child(key, self.get(key))

    def number(self, key: str, minimum: float | None = None, positive: bool = False) -> float:
        value = self.get(key)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise self.error(f"expected a finite number, got {value!r}", key)
        if positive and value <= 0:
            raise self.error(f"expected a number > 0, got {value!r}", key)
        if minimum is not None and value < minimum:
            raise self.error(f"expected a number >= {minimum}, got {value!r}", key)
        return float(value)

    def integer(self, key: str, lo: int | None = None, hi: int | None = None) -> int:
        value = self.get(key)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(f"expected an integer, got {value!r}", key)
        if (lo is not None and value < lo) or (hi is not None and value > hi):
            raise self.error(f"expected an integer in [{lo}, {hi}], got {value}", key)
        return value

    def string(self, key: str, choices: tuple[str, ...] | None = None) -> str:
        value = self.get(key)
        if not isinstance(value, str) or not value:
            raise self.error(f"expected a non-empty string, got {value!r}", key)
        if choices is not None and value not in choices:
            raise self.error(f"expected one of {', '.join(choices)}, got {value!r}", key)
        return value

    def vector(self, key: str, length: int) -> tuple[float, ...]:
        value = self.get(key)
        if not isinstance(value, list) or len(value) != length:
            raise self.error(f"expected a list of {length} numbers, got {value!r}", key)
        items = self.child(key, dict(enumerate(value)))
        return tuple(items.number(i) for i in range(length))  # type: ignore[arg-type]

    def strings(self, key: str, length: int | None = None) -> tuple[str, ...]:
        value = self.get(key)
        if not isinstance(value, list) or not all(isinstance(v, str) and v for v in value):
            raise self.error(f"expected a list of names, got {value!r}", key)
        if length is not None and len(value) != length:
            raise self.error(f"expected {length} names, got {len(value)}", key)
        return tuple(value)


def load_robot(directory: str | Path = DEFAULT_ROBOT_DIR, *, check_models: bool = True) -> Robot:
    """Read `<directory>/robot.yaml`, validate every field and, by default, cross-check both model files."""
    directory = Path(directory)
    file = directory / "robot.yaml"
    if not file.is_file():
        raise RobotConfigError(f"{file}: no such file (expected a robot description directory)")
    try:
        data = yaml.load(file.read_text(), Loader=_UniqueKeyLoader)  # a SafeLoader: builds no Python objects
    except (OSError, UnicodeDecodeError) as exc:
        raise RobotConfigError(f"{file}: cannot read it ({exc})") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = f" line {mark.line + 1}" if mark is not None else ""
        raise RobotConfigError(f"{file}:{line}: not valid YAML ({getattr(exc, 'problem', exc)})") from None
    top = _Reader(file, data)
    top.mapping(
        {
            "name",
            "kinematics",
            "mjcf",
            "urdf",
            "control",
            "links",
            "imu",
            "can",
            "motor_models",
            "parallel_ankles",
            "joints",
            "command_limits",
            "policy_digests",
            "rest_pose",
        }
    )

    control = top.sub("control")
    control.mapping({"policy_rate_hz", "physics_timestep"})
    rate = control.number("policy_rate_hz", positive=True)
    if rate > MAX_POLICY_RATE_HZ:
        raise control.error(f"expected at most {MAX_POLICY_RATE_HZ:g} Hz, got {rate:g}", "policy_rate_hz")
    timestep = control.number("physics_timestep", positive=True)
    steps = 1.0 / (rate * timestep)
    if abs(steps - round(steps)) > 1e-6:
        raise control.error(
            f"expected a whole number of physics steps per policy step, got {steps:.3f}", "physics_timestep"
        )

    links = _read_links(top.sub("links"))
    imu = top.sub("imu")
    imu.mapping({"source", "device", "baud"})
    can_config = _read_can(top.sub("can"))

    models = top.sub("motor_models")
    if not isinstance(models.data, dict) or not models.data:
        raise models.error("expected a mapping of motor model names to their limits")
    motor_models = {}
    for name in models.data:
        entry = models.sub(name)
        entry.mapping({"torque_limit", "velocity_limit", "armature", "damping", "frictionloss"})
        motor_models[str(name)] = MotorModel(
            str(name),
            entry.number("torque_limit", positive=True),
            entry.number("velocity_limit", positive=True),
            entry.number("armature", 0),
            entry.number("damping", 0),
            entry.number("frictionloss", 0),
        )

    joints = _read_joints(top.sub("joints"), motor_models, set(can_config.ports))
    ankles = _read_ankles(top.sub("parallel_ankles"), {j.name: j for j in joints})

    robot = Robot(
        name=top.string("name"),
        directory=directory,
        kinematics_path=directory / top.string("kinematics"),
        mjcf_path=directory / top.string("mjcf"),
        urdf_path=directory / top.string("urdf"),
        policy_rate_hz=rate,
        physics_timestep=timestep,
        links=links,
        imu=ImuConfig(imu.string("source", IMU_SOURCES), imu.string("device"), imu.integer("baud", 1)),
        can=can_config,
        motor_models=motor_models,
        parallel_ankles=ankles,
        joints=joints,
        command_limits=_read_command_limits(top.sub("command_limits")),
        policy_digests=_read_policy_digests(top),
        rest_pose=_read_rest_pose(top, {j.name: j for j in joints}),
    )
    if not robot.kinematics_path.is_file():
        raise top.error(f"file {robot.kinematics_path} does not exist", "kinematics")
    if check_models:
        from hiwalk.model_check import check_models as _check

        _check(robot)
    return robot


def _read_can(can: _Reader) -> CanConfig:
    """The bus and the firmware table its motors speak, checked against what that table can carry."""
    can.mapping({"firmware", "fd", "bitrate", "data_bitrate", "ports", "command_timeout_ms"})
    table = FIRMWARE_TABLES[can.string("firmware", tuple(FIRMWARE_TABLES))]
    fd = can.get("fd")
    if not isinstance(fd, bool):
        raise can.error(f"expected true or false, got {fd!r}", "fd")
    if table.fd and not fd:
        raise can.error(f"firmware {table.name} speaks CAN-FD only (its MIT and state frames exceed 8 bytes): "
                        "expected true", "fd")
    timeout = COMMAND_TIMEOUT_MS
    return CanConfig(
        firmware=table.name,
        fd=fd,
        bitrate=can.integer("bitrate", 1),
        data_bitrate=can.integer("data_bitrate", 1),
        ports=can.strings("ports"),
        command_timeout_ms=can.integer("command_timeout_ms", timeout.start, timeout.stop - 1),
    )


def _read_links(links: _Reader) -> Links:
    links.mapping({"base", "imu", "feet", "hands", "knees"})
    return Links(
        base=links.string("base"),
        imu=links.string("imu"),
        feet=links.strings("feet", 2),  # type: ignore[arg-type]
        hands=links.strings("hands", 2),
        knees=links.strings("knees", 2),  # type: ignore[arg-type]
    )


def _read_joints(joints: _Reader, motor_models: dict[str, MotorModel], ports: set[str]) -> tuple[Joint, ...]:
    if not isinstance(joints.data, list) or not joints.data:
        raise joints.error("expected a list of joints")
    result: list[Joint] = []
    seen_names: set[str] = set()
    seen_ids: dict[tuple[str, int], str] = {}
    for i, raw in enumerate(joints.data):
        entry = joints.child(i, raw)
        if isinstance(raw, dict) and isinstance(raw.get("name"), str):
            entry.path = f"{joints.path}[{i}] ({raw['name']})"
        entry.mapping(
            {
                "name",
                "role",
                "policy_index",
                "axis",
                "position_limits",
                "velocity_limit",
                "effort_limit",
                "default_position",
                "kp",
                "kd",
                "motor",
            }
        )
        name = entry.string("name")
        if name in seen_names:
            raise entry.error(f"duplicate joint name {name!r}", "name")
        seen_names.add(name)
        role = entry.string("role", ROLES)
        policy_index = entry.integer("policy_index", 0) if role == "policy" else None
        if role == "held" and "policy_index" in raw:
            raise entry.error("a held joint has no policy_index", "policy_index")
        axis = entry.vector("axis", 3)
        if abs(np.linalg.norm(axis) - 1.0) > 1e-6:
            raise entry.error(f"expected a unit vector, got {list(axis)}", "axis")
        lower, upper = entry.vector("position_limits", 2)
        if lower > upper:
            raise entry.error(f"lower limit {lower} > upper limit {upper}", "position_limits")
        if lower == upper:
            raise entry.error(f"an empty range [{lower}, {upper}]: the joint could not move", "position_limits")
        default = entry.number("default_position")
        if not lower <= default <= upper:
            raise entry.error(f"{default} is outside position_limits [{lower}, {upper}]", "default_position")

        motor = entry.sub("motor")
        motor.mapping({"port", "id", "model", "direction", "zero_offset"})
        port = motor.string("port")
        if port not in ports:
            raise motor.error(f"unknown port {port!r} (can.ports lists {', '.join(sorted(ports))})", "port")
        motor_id = motor.integer("id", 1, 126)
        if (port, motor_id) in seen_ids:
            raise motor.error(
                f"CAN id {motor_id} on {port} is already used by {seen_ids[port, motor_id]}", "id"
            )
        seen_ids[port, motor_id] = name
        model = motor.string("model")
        if model not in motor_models:
            raise motor.error(
                f"unknown motor model {model!r} (motor_models lists {', '.join(motor_models)})", "model"
            )
        direction = motor.integer("direction")
        if direction not in (-1, 1):
            raise motor.error(f"expected 1 or -1, got {direction}", "direction")

        result.append(
            Joint(
                name=name,
                role=role,
                policy_index=policy_index,
                axis=axis,  # type: ignore[arg-type]
                position_limits=(lower, upper),
                velocity_limit=entry.number("velocity_limit", positive=True),
                effort_limit=entry.number("effort_limit", positive=True),
                default_position=default,
                # A joint without stiffness or damping is not held: the robot folds at it, or PD oscillates.
                kp=entry.number("kp", positive=True),
                kd=entry.number("kd", positive=True),
                motor=Motor(port, motor_id, motor_models[model], direction, motor.number("zero_offset")),
            )
        )
    indices = sorted(j.policy_index for j in result if j.policy_index is not None)
    if indices != list(range(len(indices))):
        raise joints.error(f"policy_index values must be 0..{len(indices) - 1} each once, got {indices}")
    return tuple(result)


def _read_rest_pose(top: _Reader, joints: dict[str, Joint]) -> dict[str, float]:
    if "rest_pose" not in top.data:
        return {}
    pose = top.sub("rest_pose")
    pose.mapping(set(joints))
    result = {}
    for name in pose.data:
        lower, upper = joints[name].position_limits
        value = pose.number(name)
        if not lower <= value <= upper:
            raise pose.error(f"{value} is outside {name}'s position_limits [{lower}, {upper}]", name)
        result[name] = value
    return result


def _read_ankles(ankles: _Reader, joints: dict[str, Joint]) -> tuple[ParallelAnkle, ...]:
    if not isinstance(ankles.data, list):
        raise ankles.error("expected a list of {pitch, roll} joint pairs")
    result = []
    linked: set[str] = set()
    for i, raw in enumerate(ankles.data):
        entry = ankles.child(i, raw)
        entry.mapping({"pitch", "roll"})
        pair = ParallelAnkle(entry.string("pitch"), entry.string("roll"))
        for key in ("pitch", "roll"):
            name = getattr(pair, key)
            if name not in joints:
                raise entry.error(f"unknown joint {name!r}", key)
            if name in linked:
                raise entry.error(f"joint {name!r} is already in a parallel ankle", key)
            linked.add(name)
        pitch, roll = joints[pair.pitch], joints[pair.roll]
        if pitch.motor.port != roll.motor.port:
            raise entry.error("both motors of a parallel ankle must be on one CAN port")
        # Equal motor gains give a diagonal joint stiffness only when pitch and roll ask for the same gains.
        if (pitch.kp, pitch.kd) != (roll.kp, roll.kd):
            raise entry.error(
                f"pitch and roll need equal kp and kd (got {pitch.kp}/{pitch.kd} and "
                f"{roll.kp}/{roll.kd}): the linkage couples them"
            )
        result.append(pair)
    return tuple(result)


def _read_command_limits(limits: _Reader) -> dict[str, tuple[float, float]]:
    limits.mapping(set(COMMAND_AXES))
    result = {}
    for axis in COMMAND_AXES:
        low, high = limits.vector(axis, 2)
        # A stop is a zero command: it must be one the robot may be given.
        if not low <= 0.0 <= high or low == high:
            raise limits.error(f"expected [low, high] with low <= 0 <= high and low < high, got [{low}, {high}]",
                               axis)
        result[axis] = (low, high)
    return result


def _read_policy_digests(top: _Reader) -> tuple[str, ...] | None:
    if "policy_digests" not in top.data:  # optional: no pin
        return None
    digests = top.strings("policy_digests")
    if not digests:
        raise top.error("expected at least one sha256 (leave the field out to allow any policy)", "policy_digests")
    for i, digest in enumerate(digests):
        if not _DIGEST.fullmatch(digest):
            raise top.child("policy_digests", digests).error(
                f"expected a sha256 in 64 lowercase hex digits (hiwalk-deploy prints it), got {digest!r}", i)
    return digests
