"""A MuJoCo Hi whose motors answer on the CAN bus as the firmware does.

The PD actuators of hi.xml become pure torque motors; the torque comes from each motor's firmware law
(hiwalk.mock.firmware) computed in motor space and mapped to the joints through the transmission's
transpose, so a host that gets the ankle linkage wrong cannot hold the pose. A physics step first reads
every frame waiting on each port and answers it (replies carry the state at the start of the step), then
runs the firmware, applies the torques and steps MuJoCo; the IMU frame goes out at its own rate.

`run_realtime` paces the steps by the wall clock and reads the bus at every step: the host is another
process. `advance` runs them as fast as it can for a host in this thread (lockstep, the in-process real-time
mock), which cannot send while the mock steps: it reads the bus at its first step only, which saves the
empty polls of the other steps. Frames another thread sends during an `advance` are read by the next one.
Frames carry their send time: simulated under `advance` (the host in this thread lives on it), wall time under
`run_realtime`. MockFaults injects what a bad wire or a bad motor does: loss each way, delay, replays,
silent motors, fault codes, heat, glitched readings, a silent or frozen IMU.
"""

from __future__ import annotations

import heapq
import itertools
import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import can
import mujoco
import numpy as np

from hiwalk.hal.bus import CanChannels
from hiwalk.hal.errors import HalError
from hiwalk.hal.imu_frames import IMU_FRAME_ID, ImuSample, encode_imu_frame
from hiwalk.hal.protocol import (
    BROADCAST_ID,
    CLASSIC_MIT_REPLY_QUERY,
    ChangeId,
    CommandTimeout,
    DataType,
    FrameKind,
    ManyAction,
    Mode,
    MotorCommand,
    PeriodicReply,
    ProtocolError,
    Query,
    Reboot,
    SaveSettings,
    SetZero,
    StateRequest,
    SystemCommand,
    VersionItem,
    VersionQuery,
    decode_classic_mit,
    decode_command,
    decode_enable_many,
    decode_mit_many,
    decode_system_command,
    encode_acknowledgement,
    encode_model_reply,
    encode_older_version_answer,
    encode_reply,
    encode_version_reply,
    firmware_table,
    frame_kind,
    older_version_query_target,
    parse_id,
)
from hiwalk.hal.transmission import Transmission
from hiwalk.mock.actuators import ActuatorModel, DelayLine
from hiwalk.mock.firmware import FirmwareIdentity, MotorFirmware
from hiwalk.mock.poses import HANGING_HEIGHT, INITIAL_POSES
from hiwalk.robot import Robot
from hiwalk.terrain.config import TerrainConfig
from hiwalk.terrain.layout import build_terrain
from hiwalk.terrain.mjcf import terrain_model_spec

_MAX_DELAYED_REPLIES = 4096
_MAX_LAG_S = 0.1  # run_realtime gives up catching up beyond this and lets the simulation fall behind
_TIME_EPS = 1e-9  # data.time sums physics_dt steps: compare due times with this slack


@dataclass
class MockFaults:
    """Fault knobs; change them at any time, they act from the next physics step."""

    drop_rate: float = 0.0  # fraction of replies lost on the wire
    command_drop_rate: float = 0.0  # fraction of the host's frames lost before a motor hears them
    reply_delay_s: float = 0.0  # simulated time between a command and its reply
    replay_after_s: float = 0.0  # > 0: every reply goes out a second time, this long after the first
    silent_motors: tuple[str, ...] = ()  # joint names whose motors neither hear nor answer (cable off)
    fault_codes: dict[str, int] = field(default_factory=dict)  # joint name -> fault byte the motor latches
    # joint name -> (shaft position rad, speed rad/s) its motor reports instead of the truth (a glitch)
    glitch: dict[str, tuple[float, float]] = field(default_factory=dict)
    temperature_ramp_c_per_s: float = 0.0  # every motor heats at this rate
    imu_dropout: bool = False  # no IMU frames while set
    imu_frozen: bool = False  # the IMU repeats its last frame (same sequence number and values)


@dataclass
class MockStats:
    frames_in: int = 0  # frames read from the bus (all ports)
    replies: int = 0  # replies put on the bus
    dropped: int = 0  # replies lost to MockFaults.drop_rate
    commands_dropped: int = 0  # host frames lost to MockFaults.command_drop_rate
    refused: int = 0  # commands the firmware refused (unsupported mode, latched timeout)
    bad_frames: int = 0  # frames no decoder accepted
    encode_errors: int = 0  # replies whose values did not fit the wire
    overflows: int = 0  # frames python-can could not deliver (a reader's queue full)
    imu_frames: int = 0


class MockRobot:
    def __init__(
        self,
        robot: Robot,
        *,
        interface: str = "virtual",
        channels: dict[str, str] | None = None,
        physics_dt: float = 0.001,
        faults: MockFaults | None = None,
        seed: int = 0,
        initial: str = "standing",
        imu_rate_hz: float = 500.0,
        imu_port: str | None = None,
        imu_gyro_noise: float = 0.0,
        imu_accel_noise: float = 0.0,
        identities: Mapping[str, FirmwareIdentity] | None = None,
        terrain: TerrainConfig | None = None,
        actuators: ActuatorModel | None = None,
    ) -> None:
        """`identities`: joint name -> what that motor's firmware reports (the others: robot.yaml's model and
        the oldest firmware robot.yaml's table accepts, in the current layouts). `terrain`: the ground (None or
        disabled: hi.xml's plane); the robot stands at its tile (0, 0)'s centre, the origin, at z = 0.
        `actuators`: the motor model (hiwalk.mock.actuators; None: robot.yaml's)."""
        if initial not in INITIAL_POSES:
            raise ValueError(f"MockRobot initial={initial!r}: expected one of {', '.join(INITIAL_POSES)}")
        if not physics_dt > 0:
            raise ValueError(f"MockRobot physics_dt={physics_dt!r}: expected a positive number of seconds")
        self.robot, self.interface, self.physics_dt = robot, interface, physics_dt
        self.channels = dict(channels) if channels is not None else {port: port for port in robot.can.ports}
        missing = [port for port in robot.can.ports if port not in self.channels]
        if missing:
            raise HalError(f"MockRobot channels: no channel for port {missing[0]} (robot.yaml lists "
                           f"{', '.join(robot.can.ports)})")
        self.faults = faults if faults is not None else MockFaults()
        self.imu_port = imu_port or robot.can.ports[0]
        self.imu_gyro_noise, self.imu_accel_noise = imu_gyro_noise, imu_accel_noise
        self.stats = MockStats()
        self.table = firmware_table(robot.can.firmware)
        self.transmission = Transmission(robot)
        self.terrain = terrain if terrain is not None and terrain.enabled else None
        self.actuators = actuators if actuators is not None else ActuatorModel.defaults(robot)
        self.model = self._build_model(initial)
        self.data = mujoco.MjData(self.model)
        self._joint_qpos = np.array([self.model.joint(j.name).qposadr[0] for j in robot.joints])
        self._joint_dof = np.array([self.model.joint(j.name).dofadr[0] for j in robot.joints])
        self._actuators = np.array([self.model.actuator(j.name).id for j in robot.joints])
        self.actuators.apply_to_model(self.model, self._joint_dof)
        mujoco.mj_setConst(self.model, self.data)  # armature enters the derived constants (friction's softness)
        self._reset(initial)

        models = [j.motor.model for j in robot.joints]
        self.firmware = MotorFirmware(self.actuators["torque_limit"], np.array([m.velocity_limit for m in models]),
                                      robot.can.command_timeout_ms / 1000.0)
        self.firmware.set_motor_model(self.actuators["kp_scale"], self.actuators["kd_scale"],
                                      self.actuators["no_load_speed"])
        self._in_transit = DelayLine(self.actuators["delay_s"], physics_dt)
        self._motor_ids = [j.motor.id for j in robot.joints]
        self._ports = [j.motor.port for j in robot.joints]
        self._index = {(j.motor.port, j.motor.id): i for i, j in enumerate(robot.joints)}
        self._joint_index = {name: i for i, name in enumerate(robot.joint_names)}
        self.identities = self._identities(identities or {})
        self._older = np.array([identity.older_protocol for identity in self.identities])
        self._rng = np.random.default_rng(seed)
        self._channels = CanChannels(self.interface, self.channels, robot.can.ports, fd=robot.can.fd)
        self._buses = self._channels.buses
        # (due, order, port, id, data): a heap, as delayed replies and replays come due out of order
        self._delayed: list[tuple[float, int, str, int, bytes]] = []
        self._order = itertools.count()
        self._imu_frame: tuple[int, bytes] | None = None
        self._wall_stamps = False  # run_realtime: the host lives on the wall clock, not on simulated time
        self._period_s = np.zeros(len(robot.joints))
        self._period_query: list[Query] = [Query.STATE] * len(robot.joints)
        self._next_periodic_s = np.zeros(len(robot.joints))
        self._imu_every = max(1, round(1.0 / (imu_rate_hz * physics_dt)))
        self._imu_sensors = {name: self.model.sensor(name) for name in ("imu_quat", "imu_gyro", "imu_acc")}
        self._imu_sequence = 0
        self._steps = 0
        self._encoder = np.zeros(len(robot.joints))
        self._motor_velocity = np.zeros(len(robot.joints))
        self._silent = np.zeros(len(robot.joints), dtype=bool)

    def _identities(self, given: Mapping[str, FirmwareIdentity]) -> list[FirmwareIdentity]:
        unknown = sorted(set(given) - set(self.robot.joint_names))
        if unknown:
            raise ValueError(f"MockRobot identities: unknown joint {unknown[0]!r} (robot.yaml lists "
                             f"{', '.join(self.robot.joint_names)})")
        return [given.get(j.name, FirmwareIdentity(self.table.min_version, j.motor.model.name))
                for j in self.robot.joints]

    # ----------------------------------------------------------------------------------------------------
    def _build_model(self, initial: str) -> mujoco.MjModel:
        spec = terrain_model_spec(str(self.robot.mjcf_path), self.terrain and build_terrain(self.terrain))
        if initial == "hanging":
            base = spec.body(self.robot.links.base)
            spec.delete(base.first_joint())
            base.pos = [0.0, 0.0, HANGING_HEIGHT]
            for key in list(spec.keys):
                spec.delete(key)
        model = spec.compile()
        model.opt.timestep = self.physics_dt
        # Pure torque motors: the firmware computes the torque, MuJoCo applies it.
        joint_limits = self.transmission.motor_torque_limits_in_joint_space(self.actuators["torque_limit"])
        for joint, limit in zip(self.robot.joints, joint_limits, strict=True):
            actuator = model.actuator(joint.name)
            actuator.gainprm[:] = 0.0
            actuator.gainprm[0] = 1.0
            actuator.biasprm[:] = 0.0
            actuator.ctrlrange[:] = (-limit, limit)
        model.actuator_ctrllimited[:] = 1
        model.actuator_forcelimited[:] = 0
        return model

    def _reset(self, initial: str) -> None:
        if initial == "standing":
            mujoco.mj_resetDataKeyframe(self.model, self.data, self.model.key("default").id)
        else:
            mujoco.mj_resetData(self.model, self.data)
            self.data.qpos[self._joint_qpos] = self.robot.array("default_position")
        self.data.ctrl[:] = 0.0
        mujoco.mj_forward(self.model, self.data)

    # ----------------------------------------------------------------------------------------------------
    @property
    def sim_time(self) -> float:
        return float(self.data.time)

    def joint_positions(self) -> np.ndarray:
        return self.data.qpos[self._joint_qpos].copy()

    def joint_velocities(self) -> np.ndarray:
        return self.data.qvel[self._joint_dof].copy()

    def joint_torques(self) -> np.ndarray:
        """The torque the motors put on each joint during the last step."""
        return self.data.ctrl[self._actuators].copy()

    def open(self) -> None:
        self._channels.open()

    def close(self) -> None:
        self._channels.close()

    def __enter__(self) -> MockRobot:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def advance(self, seconds: float) -> None:
        """Run round(seconds / physics_dt) physics steps, as fast as the machine allows; the frames on the bus
        are read at the first."""
        for step in range(round(seconds / self.physics_dt)):
            self._step(read_bus=step == 0)

    def wait_for_host(self, stop_event: threading.Event, poll_s: float = 0.01) -> bool:
        """Hold the simulation until the first frame arrives (and take it); False if stop_event came first."""
        while not stop_event.is_set():
            for port, bus in self._buses.items():
                message = bus.recv(poll_s)
                if message is not None:
                    self._on_frame(port, message, self.sim_time)
                    return True
        return False

    def run_realtime(self, stop_event: threading.Event) -> None:
        """Step in pace with the wall clock until stop_event is set; frames are stamped with wall time."""
        self._wall_stamps = True
        wall_start, sim_start = time.monotonic(), self.sim_time
        while not stop_event.is_set():
            behind = (time.monotonic() - wall_start) - (self.sim_time - sim_start)
            if behind > _MAX_LAG_S:
                wall_start += behind
            elif behind >= 0:
                self._step()
            else:
                stop_event.wait(-behind)

    # ----------------------------------------------------------------------------------------------------
    def _step(self, read_bus: bool = True) -> None:
        now = self.sim_time
        q, qdot = self.data.qpos[self._joint_qpos], self.data.qvel[self._joint_dof]
        self._encoder = self.transmission.joint_to_motor_position(q)
        self._motor_velocity = self.transmission.joint_to_motor_velocity(qdot)
        self._apply_fault_knobs()
        for port, bus in self._buses.items() if read_bus else ():
            for _ in range(_MAX_DELAYED_REPLIES):
                message = bus.recv(0)
                if message is None:
                    break
                if self.faults.command_drop_rate > 0 and self._rng.random() < self.faults.command_drop_rate:
                    self.stats.commands_dropped += 1
                    continue
                self._on_frame(port, message, now)
        self._send_due(now)
        for i, command in self._in_transit.due(now):
            if not self.firmware.command(i, command, now):
                self.stats.refused += 1
        torque = self.firmware.step(self._encoder, self._motor_velocity, now)
        self.data.ctrl[self._actuators] = self.transmission.motor_to_joint_torque(torque)
        self.firmware.temperature += self.faults.temperature_ramp_c_per_s * self.physics_dt
        mujoco.mj_step(self.model, self.data)
        self._steps += 1
        if self._steps % self._imu_every == 0 and not self.faults.imu_dropout:
            self._publish_imu(now)

    def _apply_fault_knobs(self) -> None:
        self._silent[:] = False
        for name in self.faults.silent_motors:
            self._silent[self._joint(name, "silent_motors")] = True
        codes = np.zeros(len(self.robot.joints), dtype=int)
        for name, code in self.faults.fault_codes.items():
            codes[self._joint(name, "fault_codes")] = code
        self.firmware.inject_faults(codes)

    def _joint(self, name: str, knob: str) -> int:
        try:
            return self._joint_index[name]
        except KeyError:
            raise ValueError(f"MockFaults.{knob}: unknown joint {name!r} (robot.yaml lists "
                             f"{', '.join(self.robot.joint_names)})") from None

    def _targets(self, port: str, motor_id: int) -> list[int]:
        """The motors a frame of this table addresses; motors on the older protocol hear none of them."""
        if motor_id == BROADCAST_ID:
            return [i for i, p in enumerate(self._ports) if p == port and not self._silent[i] | self._older[i]]
        i = self._index.get((port, motor_id))
        return [] if i is None or self._silent[i] or self._older[i] else [i]

    def _on_frame(self, port: str, message: can.Message, now: float) -> None:
        self.stats.frames_in += 1
        if message.is_error_frame or message.arbitration_id == IMU_FRAME_ID:
            return
        arbitration_id, data = message.arbitration_id, bytes(message.data)
        older_target = older_version_query_target(arbitration_id, data)
        if older_target is not None:
            self._answer_older_query(port, older_target, now)
            return
        try:
            kind = frame_kind(arbitration_id, data)
            if kind is FrameKind.MOTOR_COMMAND:
                motor_id, command, query = decode_command(arbitration_id, data, table=self.table)
                reply_type = parse_id(arbitration_id).dtype
                for i in self._targets(port, motor_id):
                    self._command(i, command, now, query, reply_type)
            elif kind is FrameKind.CLASSIC_MIT:
                motor_id, command = decode_classic_mit(arbitration_id, data, table=self.table)
                for i in self._targets(port, motor_id):
                    self._command(i, command, now, CLASSIC_MIT_REPLY_QUERY, DataType.INT16)
            elif kind is FrameKind.MIT_MANY:
                commands, query = decode_mit_many(arbitration_id, data, table=self.table)
                for motor_id, command in commands.items():
                    for i in self._targets(port, motor_id):
                        self._command(i, command, now, query, DataType.INT16)
            elif kind is FrameKind.ENABLE_MANY:
                action, motor_ids, query = decode_enable_many(arbitration_id, data, table=self.table)
                for motor_id in motor_ids:
                    for i in self._targets(port, motor_id):
                        self._enable(i, action, now)
                        self._reply(i, query, DataType.INT16, now)
            elif kind is FrameKind.SYSTEM_COMMAND:
                motor_id, system = decode_system_command(arbitration_id, data, table=self.table)
                reply_type = parse_id(arbitration_id).dtype
                for i in self._targets(port, motor_id):
                    self._system(i, system, now, reply_type)
        except ProtocolError:
            self.stats.bad_frames += 1

    def _command(self, i: int, command: MotorCommand, now: float, query: Query, reply_type: DataType) -> None:
        if self._in_transit.delays(i):  # the motor model's transport delay: it acts later, it answers now
            self._in_transit.push(i, command, now)
        elif not self.firmware.command(i, command, now):
            self.stats.refused += 1
        self._reply(i, query, reply_type, now)

    def _enable(self, i: int, action: ManyAction, now: float) -> None:
        if action is ManyAction.STOP or action is ManyAction.BRAKE:
            mode = Mode.STOP if action is ManyAction.STOP else Mode.BRAKE
            self.firmware.command(i, MotorCommand(mode), now)
        elif action is ManyAction.REBOOT:
            self.firmware.reboot(i)
        else:
            self.firmware.set_zero(i, self._encoder[i])

    def _answer_older_query(self, port: str, motor_id: int, now: float) -> None:
        i = self._index.get((port, motor_id))
        identity = None if i is None or self._silent[i] else self.identities[i]
        if identity is not None and identity.older_protocol and identity.firmware is not None:
            self._queue(port, *encode_older_version_answer(motor_id, identity.firmware), now)

    def _identify(self, i: int, item: VersionItem, now: float) -> None:
        identity, motor_id = self.identities[i], self._motor_ids[i]
        if item is VersionItem.MODEL:
            if identity.model is not None:
                frame = encode_model_reply(motor_id, identity.model, nibbles=identity.model_nibbles)
                self._queue(self._ports[i], *frame, now)
            return
        version = identity.firmware if item is VersionItem.FIRMWARE else identity.hardware
        if version is not None:
            self._queue(self._ports[i], *encode_version_reply(motor_id, item, version, identity.version_layout),
                        now)

    def _system(self, i: int, command: SystemCommand, now: float, reply_type: DataType) -> None:
        if isinstance(command, StateRequest):
            self._reply(i, command.query, reply_type, now)
        elif isinstance(command, VersionQuery):
            self._identify(i, command.item, now)
        elif isinstance(command, CommandTimeout):
            self.firmware.set_timeout(i, command.timeout_ms / 1000.0)
        elif isinstance(command, PeriodicReply):
            self._period_s[i] = command.period_us * 1e-6
            self._period_query[i] = command.query
            self._next_periodic_s[i] = now
        elif isinstance(command, SetZero):
            self.firmware.set_zero(i, self._encoder[i])
        elif isinstance(command, Reboot):
            self.firmware.reboot(i)
        elif isinstance(command, ChangeId):
            port = self._ports[i]
            del self._index[port, self._motor_ids[i]]
            self._motor_ids[i] = command.new_id
            self._index[port, command.new_id] = i
        # SaveSettings: the mock keeps its settings for its lifetime anyway.
        if self.identities[i].acknowledges and isinstance(command, (PeriodicReply, SaveSettings, SetZero, Reboot,
                                                                     ChangeId)):
            self._queue(self._ports[i], *encode_acknowledgement(self._motor_ids[i]), now)

    def _reply(self, i: int, query: Query, reply_type: DataType, now: float) -> None:
        state = self.firmware.state(i, self._motor_ids[i], self._encoder[i], self._motor_velocity[i])
        glitch = self.faults.glitch.get(self.robot.joint_names[i])
        if glitch is not None:
            state = replace(state, position=glitch[0], velocity=glitch[1])
        dtype = DataType.INT16 if reply_type is DataType.ONE_TO_MANY_INT16 else reply_type
        try:
            frame = encode_reply(state, table=self.table, query=query, dtype=dtype)
        except ProtocolError:
            self.stats.encode_errors += 1
            return
        self._queue(self._ports[i], *frame, now)

    def _queue(self, port: str, arbitration_id: int, data: bytes, now: float) -> None:
        faults = self.faults
        if faults.drop_rate > 0 and self._rng.random() < faults.drop_rate:
            self.stats.dropped += 1
            return
        if faults.reply_delay_s > 0:
            self._later(now + faults.reply_delay_s, port, arbitration_id, data)
        else:
            self._send(port, arbitration_id, data, now)
        if faults.replay_after_s > 0:
            self._later(now + faults.reply_delay_s + faults.replay_after_s, port, arbitration_id, data)

    def _later(self, due: float, port: str, arbitration_id: int, data: bytes) -> None:
        if len(self._delayed) >= _MAX_DELAYED_REPLIES:
            self.stats.overflows += 1
            return
        heapq.heappush(self._delayed, (due, next(self._order), port, arbitration_id, data))

    def _send_due(self, now: float) -> None:
        while self._delayed and self._delayed[0][0] <= now + _TIME_EPS:
            _, _, port, arbitration_id, data = heapq.heappop(self._delayed)
            self._send(port, arbitration_id, data, now)
        if not self._period_s.any():  # no motor sends periodic replies: skip the vector test
            return
        due = (self._period_s > 0) & (now + _TIME_EPS >= self._next_periodic_s) & ~self._silent
        for i in np.flatnonzero(due):
            self._reply(int(i), self._period_query[i], DataType.INT16, now)
            self._next_periodic_s[i] = now + self._period_s[i]  # at most one per step: periods < dt round up

    def _send(self, port: str, arbitration_id: int, data: bytes, now: float) -> None:
        """Stamped with simulated time for a host that steps the mock (it ages replies by it: MotorBus
        stamp), with wall time under run_realtime."""
        fd = self.robot.can.fd
        message = can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=True, is_fd=fd,
                              bitrate_switch=fd, timestamp=time.time() if self._wall_stamps else now)
        try:
            self._buses[port].send(message, timeout=0)
        except can.CanOperationError:
            self.stats.overflows += 1
            return
        if arbitration_id == IMU_FRAME_ID:
            self.stats.imu_frames += 1
        else:
            self.stats.replies += 1

    def _publish_imu(self, sample_time: float) -> None:
        if self.faults.imu_frozen and self._imu_frame is not None:
            arbitration_id, data = self._imu_frame
        else:
            sensor = self.data.sensordata
            quat, gyro, accel = (sensor[s.adr[0]:s.adr[0] + s.dim[0]] for s in self._imu_sensors.values())
            gyro = gyro + self._rng.normal(0.0, self.imu_gyro_noise, 3) if self.imu_gyro_noise else gyro
            accel = accel + self._rng.normal(0.0, self.imu_accel_noise, 3) if self.imu_accel_noise else accel
            sample = ImuSample(quat, gyro, accel, self._imu_sequence % (1 << 32),
                               round(sample_time * 1e6) % (1 << 32))
            self._imu_sequence += 1
            arbitration_id, data = self._imu_frame = encode_imu_frame(sample)
        if self.imu_port in self._buses:
            self._send(self.imu_port, arbitration_id, data, sample_time)

