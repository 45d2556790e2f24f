"""A MuJoCo Hi whose motors answer on the CAN bus as the firmware does: the physics, the motors' law and the IMU.

The PD actuators of hi.xml become pure torque motors; the torque comes from each motor's firmware law
(hiwalk.mock.firmware) computed in motor space and mapped to the joints through the transmission's
transpose, so a host that gets the ankle linkage wrong cannot hold the pose. A physics step first reads
every frame waiting on each port and answers it (responder.py; replies carry the state at the start of the
step, and go out through wire.py), then runs the firmware, applies the torques and steps MuJoCo; the IMU frame
goes out at its own rate.

`run_realtime` paces the steps by the wall clock and reads the bus at every step: the host is another
process. `advance` runs them as fast as it can for a host in this thread (lockstep, the in-process real-time
mock), which cannot send while the mock steps: it reads the bus at its first step only, which saves the
empty polls of the other steps. Frames another thread sends during an `advance` are read by the next one.
Frames carry their send time: simulated under `advance` (the host in this thread lives on it), wall time under
`run_realtime`. MockFaults injects what a bad wire or a bad motor does: loss each way, delay, replays,
silent motors, fault codes, heat, glitched readings, a silent or frozen IMU.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Mapping

import mujoco
import numpy as np

from hiwalk.hal.bus import CanChannels, OwnsChannels
from hiwalk.hal.errors import HalError
from hiwalk.hal.imu_frames import ImuSample, encode_imu_frame
from hiwalk.hal.protocol import firmware_table
from hiwalk.hal.transmission import Transmission
from hiwalk.mock.actuators import ActuatorModel, DelayLine
from hiwalk.mock.faults import MockFaults, MockStats
from hiwalk.mock.firmware import FirmwareIdentity, MotorFirmware
from hiwalk.mock.poses import HANGING_HEIGHT, INITIAL_POSES
from hiwalk.mock.responder import MotorResponder
from hiwalk.mock.wire import MAX_DELAYED_FRAMES, MockWire
from hiwalk.robot import Robot
from hiwalk.terrain.config import TerrainConfig
from hiwalk.terrain.layout import build_terrain
from hiwalk.terrain.mjcf import terrain_model_spec

__all__ = ["MockFaults", "MockRobot", "MockStats"]

_MAX_LAG_S = 0.1  # run_realtime gives up catching up beyond this and lets the simulation fall behind


class MockRobot(OwnsChannels):
    """The simulated robot: its physics step by step, the motors' firmware, their CAN side and the IMU frame."""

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
        self._joint_index = {name: i for i, name in enumerate(robot.joint_names)}
        self._rng = np.random.default_rng(seed)
        self._channels = CanChannels(self.interface, self.channels, robot.can.ports, fd=robot.can.fd)
        self._buses = self._channels.buses
        self.wire = MockWire(self._buses, robot.can.fd, self.faults, self.stats, self._rng)
        self.responder = MotorResponder(robot, self.table, identities or {}, self.firmware, self._in_transit,
                                        self.wire, self.faults, self.stats)
        self._imu_frame: tuple[int, bytes] | None = None
        self._imu_every = max(1, round(1.0 / (imu_rate_hz * physics_dt)))
        self._imu_sensors = {name: self.model.sensor(name) for name in ("imu_quat", "imu_gyro", "imu_acc")}
        self._imu_sequence = 0
        self._steps = 0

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
                    self.responder.on_frame(port, message, self.sim_time)
                    return True
        return False

    def run_realtime(self, stop_event: threading.Event) -> None:
        """Step in pace with the wall clock until stop_event is set; frames are stamped with wall time."""
        self.wire.wall_stamps = True
        wall_start, sim_start = time.monotonic(), self.sim_time
        while not stop_event.is_set():
            behind = (time.monotonic() - wall_start) - (self.sim_time - sim_start)
            self.stats.behind_max_s = max(self.stats.behind_max_s, behind)
            if behind > _MAX_LAG_S:
                wall_start += behind
                self.stats.behind_dropped_s += behind
            elif behind >= 0:
                self._step()
            else:
                stop_event.wait(-behind)

    # ----------------------------------------------------------------------------------------------------
    def _step(self, read_bus: bool = True) -> None:
        now = self.sim_time
        q, qdot = self.data.qpos[self._joint_qpos], self.data.qvel[self._joint_dof]
        responder = self.responder
        responder.encoder = encoder = self.transmission.joint_to_motor_position(q)
        responder.motor_velocity = motor_velocity = self.transmission.joint_to_motor_velocity(qdot)
        self._apply_fault_knobs()
        for port, bus in self._buses.items() if read_bus else ():
            for _ in range(MAX_DELAYED_FRAMES):
                message = bus.recv(0)
                if message is None:
                    break
                if self.faults.command_drop_rate > 0 and self._rng.random() < self.faults.command_drop_rate:
                    self.stats.commands_dropped += 1
                    continue
                responder.on_frame(port, message, now)
        self.wire.send_due(now)
        responder.send_periodic(now)
        for i, command in self._in_transit.due(now):
            if not self.firmware.command(i, command, now):
                self.stats.refused += 1
        torque = self.firmware.step(encoder, motor_velocity, now)
        self.data.ctrl[self._actuators] = self.transmission.motor_to_joint_torque(torque)
        self.firmware.temperature += self.faults.temperature_ramp_c_per_s * self.physics_dt
        mujoco.mj_step(self.model, self.data)
        self._steps += 1
        if self._steps % self._imu_every == 0 and not self.faults.imu_dropout:
            self._publish_imu(now)

    def _apply_fault_knobs(self) -> None:
        silent = self.responder.silent
        silent[:] = False
        for name in self.faults.silent_motors:
            silent[self._joint(name, "silent_motors")] = True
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
            self.wire.send(self.imu_port, arbitration_id, data, sample_time)

