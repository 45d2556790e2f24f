"""The safety layer: the only road from the controller to the motors.

Built from the URDF through Pinocchio (free-flyer root): position limits (shrunk by a soft margin), velocity
limits and effort limits. Every cycle it

- assesses the inputs and trips (-> DAMP) on: a motor fault code (a motor whose watchdog fired reports one), a
  run of implausible readings from one motor (over `max_bad_readings`), a motor without a good reading, or
  without a command sent to it, for nearly its command timeout (robot.yaml `can.command_timeout_ms` less
  `timeout_margin_s`: the motor's own watchdog holds its last target until then), IMU data missing or older
  than `max_imu_age_s`, a non-finite value in the state or the IMU (and, through `check_finite`, in the
  observation and the action), a motor temperature over `max_temperature_c`, base tilt over `max_tilt_rad`,
  and a torque estimate from the measured state (the PD law of the last command on the measured pose and
  speed, plus gravity) over `max_effort_ratio` x the effort limit: a motor pulled that far from its target is
  fighting something. Late cycles are no trip by themselves: every motor holds its last target under its own
  PD, and a run of them is unsafe exactly when it leaves a motor without a command for nearly its timeout,
  which the command rule measures (DAMP, which only brakes, would end a slow but standing walk on the floor);
- filters each MIT target: clamp into the soft limits, limit its change to velocity_limit * period, and pull
  it back where the estimated torque exceeds the effort limit. The estimate is the PD law on the measured
  state plus the gravity torque Pinocchio computes for the measured pose with the base oriented as the IMU
  says: what the motor produces now plus the static load it carries, an upper bound when both point the
  same way.

The loop gets a `SafeBus`, which sends `SafeCommand`s only, and only this module can make a `SafeCommand`: a
motor command that skipped the filter cannot reach a motor through the loop's bus.
"""

from __future__ import annotations

import enum
import functools
import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from hiwalk.deploy.safety_config import SafetyConfig
from hiwalk.hal.bus import JointCommand, JointState, MotorBus
from hiwalk.hal.imu_frames import ImuSample
from hiwalk.hal.protocol import Mode, describe_fault
from hiwalk.robot import Robot, RobotConfigError

GRAVITY = np.array([0.0, 0.0, -9.81])


class TripCause(enum.Enum):
    MOTOR_FAULT = "motor_fault"
    STALE_MOTOR = "stale_motor"
    STALE_IMU = "stale_imu"
    NON_FINITE = "non_finite"
    OVER_TEMPERATURE = "over_temperature"
    TILT = "tilt"
    OVERRUN = "overrun"
    IMPLAUSIBLE = "implausible"
    EFFORT = "effort"
    FOREIGN_CONTROLLER = "foreign_controller"  # another host's command frames for our motors (hal/bus_guard.py)


@dataclass(frozen=True)
class Trip:
    cause: TripCause
    detail: str
    joints: tuple[str, ...] = ()


@dataclass(frozen=True)
class FilterReport:
    """What the filter did to one MIT command, per joint (model order)."""

    position_clamped: np.ndarray  # bool: the target was outside the soft limits
    rate_limited: np.ndarray  # bool: the target moved faster than the velocity limit
    effort_limited: np.ndarray  # bool: the torque estimate exceeded the effort limit
    torque_estimate: np.ndarray  # Nm, for the target that was sent


class LimitOnsets:
    """The joints that start being clamped or effort-limited by the filter, cycle by cycle (FilterReport)."""

    KINDS = ("position_clamped", "effort_limited")

    def __init__(self, joints: int) -> None:
        self._flags = np.zeros((len(self.KINDS), joints), dtype=bool)

    def onsets(self, report: FilterReport) -> list[tuple[str, np.ndarray]]:
        """(kind, joint indices) for each kind some joint started this cycle."""
        if not (report.position_clamped.any() or report.effort_limited.any()):
            self._flags[:] = False  # nothing is limited, so nothing starts being limited: the usual cycle
            return []
        flags = np.stack([report.position_clamped, report.effort_limited])
        started = flags & ~self._flags
        self._flags = flags
        return [(kind, np.flatnonzero(row)) for kind, row in zip(self.KINDS, started, strict=True) if row.any()]


_KEY = object()


@functools.cache
def _read_only_zeros(n: int) -> np.ndarray:
    """The velocity and torque feed-forward of every command: read-only, so one array serves them all."""
    zeros = np.zeros(n)
    zeros.flags.writeable = False
    return zeros


class SafeCommand:
    """A joint command that passed the safety layer (read-only); only SafetyLayer can make one."""

    __slots__ = ("command",)

    def __init__(self, mode: Mode, position: np.ndarray, kp: np.ndarray, kd: np.ndarray, key: object) -> None:
        if key is not _KEY:
            raise TypeError("a SafeCommand is made by SafetyLayer only (mit, passive, brake)")
        position, kp, kd = (np.array(a, dtype=float) for a in (position, kp, kd))
        for array in (position, kp, kd):
            array.flags.writeable = False
        zeros = _read_only_zeros(len(position))
        self.command = JointCommand(mode, position, zeros, zeros, kp, kd)

    @property
    def mode(self) -> Mode:
        return self.command.mode


class SafeBus:
    """The motor bus as the loop sees it: it sends SafeCommands and nothing else."""

    def __init__(self, bus: MotorBus) -> None:
        self._bus = bus

    def send(self, command: SafeCommand) -> None:
        if type(command) is not SafeCommand:
            raise TypeError(f"SafeBus sends SafeCommand only, got {type(command).__name__}")
        self._bus.send(command.command)

    def request_state(self) -> None:
        """Ask every motor for its state by repeating the last SafeCommand (filtered when it was made; the
        motors hold it anyway), which feeds their watchdog too (MotorBus.repeat_command)."""
        self._bus.repeat_command()

    def receive(self, timeout_s: float) -> JointState:
        return self._bus.receive(timeout_s)

    @property
    def stats(self):
        return self._bus.stats


class SafetyLayer:
    def __init__(self, robot: Robot, period_s: float, config: SafetyConfig | None = None) -> None:
        self.robot, self.period_s = robot, period_s
        self.config = config or SafetyConfig()
        self.model = pin.buildModelFromUrdf(str(robot.urdf_path), pin.JointModelFreeFlyer())
        self._data = self.model.createData()
        idx_q, idx_v = [], []
        for name in robot.joint_names:
            if not self.model.existJointName(name):
                raise RobotConfigError(f"{robot.urdf_path}: no joint {name!r} (robot.yaml lists it)")
            joint = self.model.joints[self.model.getJointId(name)]
            if joint.nq != 1:
                raise RobotConfigError(f"{robot.urdf_path}: joint {name!r} has {joint.nq} position "
                                       "coordinates, expected 1 (a revolute joint)")
            idx_q.append(joint.idx_q)
            idx_v.append(joint.idx_v)
        self._idx_q, self._idx_v = np.array(idx_q), np.array(idx_v)
        lower = self.model.lowerPositionLimit[self._idx_q]
        upper = self.model.upperPositionLimit[self._idx_q]
        margin = self.config.soft_margin_rad
        narrow = np.flatnonzero(upper - lower <= 2 * margin)
        if narrow.size:
            i = narrow[0]
            raise ValueError(f"safety.soft_margin_rad: {margin} leaves no range for "
                             f"{robot.joint_names[i]} (limits {lower[i]}..{upper[i]})")
        self.soft_lower, self.soft_upper = lower + margin, upper - margin
        timeout_s = robot.can.command_timeout_ms / 1000.0
        self.max_motor_age_s = timeout_s - self.config.timeout_margin_s
        if self.max_motor_age_s <= period_s:
            raise ValueError(f"safety.timeout_margin_s: {self.config.timeout_margin_s} s leaves "
                             f"{self.max_motor_age_s * 1e3:.0f} ms of robot.yaml can.command_timeout_ms "
                             f"{robot.can.command_timeout_ms}, not even one {period_s * 1e3:.0f} ms period")
        self.velocity_limit = self.model.velocityLimit[self._idx_v].copy()
        self.effort_limit = self.model.effortLimit[self._idx_v].copy()
        self._max_step = self.velocity_limit * period_s  # the most a target may move in one cycle
        if robot.links.imu not in [f.name for f in self.model.frames]:
            raise RobotConfigError(f"{robot.urdf_path}: no link {robot.links.imu!r} (robot.yaml links.imu)")
        self._imu_frame = self.model.getFrameId(robot.links.imu)
        # Base at the origin with identity orientation: gravity is rotated into the base frame instead.
        self._q = pin.neutral(self.model)
        self._state: JointState | None = None
        self._last_target: np.ndarray | None = None
        self._last_gains: tuple[np.ndarray, np.ndarray] | None = None
        self._gravity = np.zeros(len(robot.joints))
        self.base_rotation = np.eye(3)
        self.tilt = 0.0
        self.measured_effort = np.zeros(len(robot.joints))  # Nm, the last assess's estimate; 0 unpowered

    # ------------------------------------------------------------------------------------------------------
    # Trips

    def assess(self, state: JointState, imu: ImuSample | None, imu_age_s: float) -> Trip | None:
        """Check this cycle's inputs; remember the state and the base orientation for the filter."""
        # Each check is one vectorised test on the good path; the details are worked out only on a trip.
        self._state = state
        names = self.robot.joint_names
        config = self.config

        if state.foreign_commands is not None:  # the motors obey whoever spoke last: nothing else here holds
            return Trip(TripCause.FOREIGN_CONTROLLER, f"another controller's command frames on the bus: "
                                                      f"{state.foreign_commands}")
        if state.fault.any():
            faulted = np.flatnonzero(state.fault)
            detail = ", ".join(f"{names[i]}: {describe_fault(int(state.fault[i]))}" for i in faulted)
            return Trip(TripCause.MOTOR_FAULT, f"motor fault: {detail}", tuple(names[i] for i in faulted))
        if state.bad_readings is not None and (state.bad_readings > config.max_bad_readings).any():
            bad = np.flatnonzero(state.bad_readings > config.max_bad_readings)
            return Trip(TripCause.IMPLAUSIBLE, f"more than {config.max_bad_readings} implausible readings in a "
                                               f"row from {', '.join(names[i] for i in bad)}",
                        tuple(names[i] for i in bad))
        limit = f"{self.max_motor_age_s * 1e3:.0f} ms (motors' timeout {self.robot.can.command_timeout_ms} ms)"
        fresh = state.age_s <= self.max_motor_age_s
        if not fresh.all():
            stale = np.flatnonzero(~fresh)
            detail = ", ".join(f"{names[i]} {state.age_s[i] * 1e3:.0f} ms" for i in stale)
            joints = tuple(names[i] for i in stale)
            return Trip(TripCause.STALE_MOTOR, f"no good reading within {limit}: {detail}", joints)
        # nan (no command sent yet) compares False: the motors' watchdog has not started either.
        starved = (np.flatnonzero(state.command_gap_s > self.max_motor_age_s)
                   if state.command_gap_s is not None else ())
        if len(starved):
            detail = ", ".join(f"{names[i]} {state.command_gap_s[i] * 1e3:.0f} ms" for i in starved)
            return Trip(TripCause.OVERRUN, f"no command sent within {limit}: {detail}",
                        tuple(names[i] for i in starved))
        if imu is None or not imu_age_s <= config.max_imu_age_s:
            age = "never received" if imu is None else f"{imu_age_s * 1e3:.0f} ms old"
            return Trip(TripCause.STALE_IMU, f"IMU data {age} (limit {config.max_imu_age_s * 1e3:.0f} ms)")
        if not (np.isfinite(state.position).all() and np.isfinite(state.velocity).all()):
            bad = np.flatnonzero(~(np.isfinite(state.position) & np.isfinite(state.velocity)))
            joints = tuple(names[i] for i in bad)
            return Trip(TripCause.NON_FINITE, f"joint state of {', '.join(joints)} is not finite", joints)
        imu_values = (*imu.quaternion, *imu.gyro)
        if not all(map(math.isfinite, imu_values)) or math.hypot(*imu.quaternion) < 0.5:
            return Trip(TripCause.NON_FINITE, f"IMU sample is not usable: {list(imu_values)}")
        hot = state.temperature > config.max_temperature_c
        if hot.any():
            detail = ", ".join(f"{names[i]} {state.temperature[i]:.1f} C" for i in np.flatnonzero(hot))
            return Trip(TripCause.OVER_TEMPERATURE, f"over {config.max_temperature_c:g} C: {detail}",
                        tuple(names[i] for i in np.flatnonzero(hot)))
        self.base_rotation = self._base_rotation(imu.quaternion, state.position)
        self.tilt = math.acos(min(max(float(self.base_rotation[2, 2]), -1.0), 1.0))
        if self.tilt > config.max_tilt_rad:
            return Trip(TripCause.TILT, f"base tilt {math.degrees(self.tilt):.1f} deg over "
                                        f"{math.degrees(config.max_tilt_rad):.1f} deg")
        self._gravity = self.gravity_torque()
        return self._effort_trip(state)

    def _effort_trip(self, state: JointState) -> Trip | None:
        """What the motors produce now: the last command's PD law on the measured state, plus gravity."""
        if self._last_target is None or self._last_gains is None:
            self.measured_effort[:] = 0.0
            return None
        kp, kd = self._last_gains
        self.measured_effort = kp * (self._last_target - state.position) - kd * state.velocity + self._gravity
        over = np.abs(self.measured_effort) > self.config.max_effort_ratio * self.effort_limit
        if not over.any():
            return None
        names = self.robot.joint_names
        detail = ", ".join(f"{names[i]} {self.measured_effort[i]:.0f} Nm (limit {self.effort_limit[i]:g})"
                           for i in np.flatnonzero(over))
        return Trip(TripCause.EFFORT, f"torque estimate from the measured state over "
                                      f"{self.config.max_effort_ratio:g} x the effort limit: {detail}",
                    tuple(names[i] for i in np.flatnonzero(over)))

    def measured_position(self) -> np.ndarray:
        """Joint positions (model order) of the state the last `assess` saw."""
        if self._state is None:
            raise RuntimeError("SafetyLayer: no state assessed yet")
        return self._state.position.copy()

    @staticmethod
    def check_finite(what: str, values: np.ndarray) -> Trip | None:
        """NaN or inf anywhere in `values` (the observation, the action) trips."""
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            return Trip(TripCause.NON_FINITE, f"{what} has {bad.size} non-finite entries (first at {bad[0]})")
        return None

    def _base_rotation(self, imu_quaternion_wxyz: tuple[float, ...], joint_position: np.ndarray
                       ) -> np.ndarray:
        """World orientation of the base link: the IMU's, less the IMU link's pose in the base frame."""
        self._q[self._idx_q] = joint_position
        pin.forwardKinematics(self.model, self._data, self._q)
        pin.updateFramePlacement(self.model, self._data, self._imu_frame)
        quaternion = pin.Quaternion(*imu_quaternion_wxyz)
        quaternion.normalize()
        world_imu = quaternion.toRotationMatrix()
        return world_imu @ self._data.oMf[self._imu_frame].rotation.T

    def gravity_torque(self) -> np.ndarray:
        """Joint torques (model order) holding the measured pose against gravity, base as assessed."""
        # With the base at identity, rotating gravity into the base frame gives the same joint torques as
        # rotating the base: one kinematics pass serves the orientation and the gravity.
        self.model.gravity.linear = self.base_rotation.T @ GRAVITY  # in place: a new Motion costs 4x more
        return pin.computeGeneralizedGravity(self.model, self._data, self._q)[self._idx_v]

    # ------------------------------------------------------------------------------------------------------
    # Commands

    def mit(self, target: np.ndarray, kp: np.ndarray, kd: np.ndarray) -> tuple[SafeCommand, FilterReport]:
        """A PD command to `target` (model order) after the filter; needs this cycle's `assess` first."""
        state = self._state
        if state is None:
            raise RuntimeError("SafetyLayer.mit before any assess(): no measured state to filter against")
        target = np.asarray(target, dtype=float)
        if not np.isfinite(target).all():
            raise ValueError("SafetyLayer.mit: non-finite target (check_finite should have tripped first)")
        kp, kd = np.asarray(kp, dtype=float), np.asarray(kd, dtype=float)
        q, qd = state.position, state.velocity

        # np.minimum / np.maximum rather than np.clip: the same result at a third of the call overhead.
        clamped = np.minimum(np.maximum(target, self.soft_lower), self.soft_upper)
        position_clamped = clamped != target
        reference = q if self._last_target is None else self._last_target
        step = self._max_step
        limited = np.minimum(np.maximum(clamped, reference - step), reference + step)
        rate_limited = limited != clamped

        gravity = self._gravity  # assess computed it for this state
        estimate = kp * (limited - q) - kd * qd + gravity
        over = np.abs(estimate) > self.effort_limit
        if over.any():
            over &= kp > 0
            bound = np.sign(estimate) * self.effort_limit
            pulled = np.where(over, q + (bound + kd * qd - gravity) / np.where(kp > 0, kp, 1.0), limited)
            final = np.minimum(np.maximum(pulled, self.soft_lower), self.soft_upper)
            estimate = kp * (final - q) - kd * qd + gravity
        else:
            final = limited
        self._last_target, self._last_gains = final, (kp, kd)
        report = FilterReport(position_clamped, rate_limited, over, estimate)
        return SafeCommand(Mode.MIT, final, kp, kd, _KEY), report

    def passive(self) -> SafeCommand:
        """Zero torque (STOP): the motors freewheel."""
        return self._unpowered(Mode.STOP)

    def brake(self) -> SafeCommand:
        """The firmware's BRAKE: phases shorted, speed-proportional damping."""
        return self._unpowered(Mode.BRAKE)

    def _unpowered(self, mode: Mode) -> SafeCommand:
        self._last_target = self._last_gains = None  # the next PD command starts from the measured pose
        zeros = np.zeros(len(self.robot.joints))
        return SafeCommand(mode, zeros, zeros, zeros, _KEY)
