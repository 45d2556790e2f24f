"""One deploy session, composed in the order it needs its parts: the robot description and the policy checked,
the run folder, the bus (and the mock, with --mock only), the probe, the loop, and the closing into damping.

`hiwalk-deploy` (hiwalk.deploy.cli) parses the command line into SessionOptions, routes the signals and turns
the session's outcome into its exit code and summary line; benchmarks and tests drive a Session directly.
"""

from __future__ import annotations

import gc
import logging
import math
import time
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from hiwalk.deploy.clock import ControlClock, LockstepClock, RealTimeClock
from hiwalk.deploy.commands import CommandError, CommandSource, command_source
from hiwalk.deploy.cycle_record import cycle_fields
from hiwalk.deploy.excitation import ExcitationCommand, ExcitationDriver
from hiwalk.deploy.loop import DeployLoop
from hiwalk.deploy.policy_driver import PolicyDriver
from hiwalk.deploy.preflight import latched_timeouts, motor_refusal
from hiwalk.deploy.realtime import RealtimeGrant, RealtimeRequest, acquire, release
from hiwalk.deploy.run_meta import run_meta
from hiwalk.deploy.safety import SafeBus, SafetyConfig, SafetyLayer
from hiwalk.deploy.session_options import SessionOptions
from hiwalk.deploy.state_machine import ExitCode, Schedule
from hiwalk.deploy.telemetry import (
    CAN_LOG_FILE,
    CanTrafficLog,
    RunLog,
    new_run_folder,
    write_meta,
)
from hiwalk.extras import missing_extra
from hiwalk.hal.bus import REPLY_WINDOW_S, UDP_REPLY_TIMEOUT_S, MotorBus, MotorInfo, expand_channels
from hiwalk.hal.errors import HalError
from hiwalk.hal.imu import CanImu, ImuSource, YesenseImu
from hiwalk.hal.interfaces import check_interface
from hiwalk.model_check import check_models
from hiwalk.observation import ObservationSpec
from hiwalk.policy import OnnxPolicy, PolicyFileError, PolicyMismatchError, check_deployable
from hiwalk.robot import Robot, RobotConfigError, read_robot

if TYPE_CHECKING:  # the mock loads MuJoCo: imported with --mock only, never on the robot
    from hiwalk.mock.actuators import ActuatorModel
    from hiwalk.mock.robot import MockRobot

# How a session ended -> the process's exit status; the session records both in meta.json, the CLI exits with it.
EXIT_CODES = {code.name.lower(): code.value for code in ExitCode}
IMU_WAIT_S = 0.5  # the first IMU sample must come within this
_log = logging.getLogger(__name__)


class SessionError(Exception):
    """A session that cannot start; `code` is a key of EXIT_CODES."""

    def __init__(self, code: str, message: str) -> None:
        super().__init__(message)
        self.code = code


def _simulated_stamp(timestamp: float) -> float:
    """The in-process mock stamps its frames with simulated time, the clock the session runs on."""
    return timestamp


def check_policy(policy: OnnxPolicy, robot: Robot, pinned: str | None = None) -> ObservationSpec:
    """The record agrees with the robot description, its command ranges lie within robot.yaml's limits and
    its digest is one this robot (and --policy-digest) allows (check_deployable); the observation spec it
    builds."""
    check_deployable(policy.metadata, robot, policy.path, pinned)
    return ObservationSpec.from_dict(policy.metadata.observation)


class Session:
    """One deploy session: everything `hiwalk-deploy` builds, in the order it needs it.

    `Session(options)` loads and checks (nothing opened yet); `open()` makes the run folder and opens the
    mock, the bus and the IMU; `connect()` probes the motors and starts the loop in PASSIVE; `loop.step()` or
    `run()` drive it; `close()` releases everything. Each step raises SessionError on a refusal.
    """

    def __init__(self, options: SessionOptions) -> None:
        self.options = options
        if options.mock and (missing := missing_extra("mock")):
            raise SessionError("usage", f"--mock {missing}")
        try:
            # The robot's computer runs Pinocchio on hi.urdf; hi.xml is checked where MuJoCo runs it.
            self.robot = read_robot(options.robot)
            check_models(self.robot, mjcf=options.mock)
        except RobotConfigError as exc:
            raise SessionError("refused", str(exc)) from None
        try:
            self.policy = OnnxPolicy(options.policy)
            self.spec = check_policy(self.policy, self.robot, options.policy_digest)
        except (PolicyFileError, PolicyMismatchError) as exc:
            raise SessionError("refused", str(exc)) from None
        try:
            self.safety = SafetyLayer(self.robot, 1.0 / self.robot.policy_rate_hz, options.safety)
        except (RobotConfigError, ValueError) as exc:
            raise SessionError("refused", f"safety layer: {exc}") from None
        self.interface = options.interface or ("virtual" if options.mock else "socketcan")
        try:
            check_interface(self.interface)
            self.channels = (expand_channels(self.robot, options.can) if options.can is not None
                             else {port: port for port in self.robot.can.ports})
        except HalError as exc:
            raise SessionError("usage", str(exc)) from None
        self.actuators = self._mock_actuators()
        self.mock: MockRobot | None = None
        self.bus: MotorBus | None = None
        self.imu: ImuSource | None = None
        self.commands: CommandSource | None = None
        self.log: RunLog | None = None
        self.loop: DeployLoop | None = None
        self.clock: ControlClock | None = None
        self.folder: Path | None = None
        self.infos: dict[str, Any] = {}
        self._meta: dict[str, Any] = {}
        self._heap_frozen = False
        self.realtime: RealtimeGrant | None = None
        self._meta_written = False  # meta.json holds its room: the ending can be written over it

    def _mock_actuators(self) -> ActuatorModel | None:
        path = self.options.mock_actuators
        if path is None:
            return None
        if not self.options.mock:
            raise SessionError("usage", "--actuators needs --mock (it is the simulated robot's motor model)")
        from hiwalk.mock.actuators import ActuatorFileError, ActuatorModel

        try:
            return ActuatorModel.from_file(path, self.robot)
        except ActuatorFileError as exc:
            raise SessionError("usage", f"--actuators {exc}") from None

    # ----------------------------------------------------------------------------------------------------
    def open(self) -> None:
        options, robot = self.options, self.robot
        # A collection of Python's oldest generation walks every tracked object: 0.35 s for 2 million (torch,
        # MuJoCo or a test suite's leftovers in the process), past the motors' command timeout. Collect now,
        # before anything that keeps time opens, and keep the collector off what exists (docs/reliability.md).
        gc.collect()
        gc.freeze()
        self._heap_frozen = True
        try:
            self.commands = (command_source(options.command, options.gamepad) if options.excite is None
                             else ExcitationCommand(options.excite.duration_s))
        except CommandError as exc:
            raise SessionError("usage", str(exc)) from None
        try:
            self.folder = new_run_folder(options.runs)
        except OSError as exc:
            raise SessionError("usage", f"--runs {options.runs}: cannot make a run folder ({exc})") from None
        driver = (PolicyDriver(robot, self.policy, self.spec) if options.excite is None
                  else ExcitationDriver(robot, options.excite))
        self._meta = run_meta(options, robot, self.policy, self.interface, self.channels, self.safety_in_force(),
                              self.actuators)
        try:
            # meta.json first, with room for its ending: the record a full disk leaves is still read whole.
            write_meta(self.folder, self._meta)
            self._meta_written = True
            self.log = RunLog(self.folder, cycle_fields(len(robot.joints), len(driver.index)))
        except OSError as exc:
            raise SessionError("usage", f"--runs {options.runs}: cannot write the run folder {self.folder} "
                                        f"({exc.strerror or exc}): nothing moved") from None
        period = 1.0 / robot.policy_rate_hz
        if options.mock:
            from hiwalk.mock.robot import MockRobot

            self.mock = MockRobot(robot, interface=self.interface, channels=self.channels,
                                  faults=options.mock_faults, seed=options.seed, initial=options.mock_initial,
                                  identities=options.mock_identities, terrain=options.mock_terrain,
                                  actuators=self.actuators)
        if options.mock_terrain is not None and self.mock is None:
            raise SessionError("usage", "--terrain needs --mock (it is the simulated robot's ground)")
        if options.lockstep:
            if self.mock is None:
                raise SessionError("usage", "--lockstep needs --mock (it steps the simulated robot)")
            self.clock = LockstepClock(self.mock, period)
        else:
            timeout = UDP_REPLY_TIMEOUT_S if self.interface == "udp_multicast" else RealTimeClock.reply_timeout_s
            self.clock = RealTimeClock(period, reply_timeout_s=timeout, simulator=self.mock)
        mock_imu = options.mock or self.interface == "udp_multicast"  # only the mock speaks UDP
        if (options.imu or ("can" if mock_imu else robot.imu.source)) == "can":
            self.imu = CanImu(clock=self.clock.now)
        else:
            self.imu = YesenseImu(robot.imu.device, baud=robot.imu.baud, clock=self.clock.now)
        self.bus = MotorBus(robot, interface=self.interface, channels=self.channels, clock=self.clock.now,
                            imu=self.imu if isinstance(self.imu, CanImu) else None,
                            one_to_many=options.one_to_many, wait=self.clock.bus_wait,
                            reply_window_s=max(REPLY_WINDOW_S, self.clock.reply_timeout_s),
                            stamp=None if self.mock is None else _simulated_stamp)
        try:
            self.bus.open()
            if self.mock is not None:
                self.mock.open()
            self.imu.open()
            self.log.can_log = CanTrafficLog(self.folder / CAN_LOG_FILE, self.interface,
                                             list(self.channels.values()), robot.can.fd)
        except HalError as exc:
            raise SessionError("hardware", str(exc)) from None
        schedule = Schedule(passive_s=options.passive_time, stand_s=options.stand_time, rest_s=options.rest_time)
        self.loop = DeployLoop(robot, driver, SafeBus(self.bus), self.imu, self.safety, self.clock,
                               self.commands, self.log, schedule, options.loop)
        self.commands.attach(self.loop)

    def connect(self) -> None:
        """Every motor answers, none reports a fault or a temperature over the limit, the IMU delivers;
        then the command timeout is set and the loop starts in PASSIVE."""
        assert self.bus is not None and self.clock is not None and self.log is not None
        assert self.imu is not None and self.loop is not None
        bus, clock, log = self.bus, self.clock, self.log
        try:
            self.infos = bus.probe(accept_unidentified=self.options.accept_unidentified_motors)
        except HalError as exc:
            raise SessionError("hardware", str(exc)) from None
        log.event(0.0, "probe", motors={name: {"port": i.port, "id": i.motor_id, "model": i.model,
                                               "firmware": str(i.firmware), "hardware": str(i.hardware),
                                               "identified": i.identified, "fault": i.fault,
                                               "temperature": i.temperature}
                                        for name, i in self.infos.items()})
        log.flush()  # nothing is driven yet: the probe's record goes to disk now
        unidentified = [name for name, info in self.infos.items() if not info.identified]
        if unidentified:
            # The operator's override, on record where the run is judged later.
            log.event(0.0, "unidentified_motors_accepted", joints=unidentified)
            self._meta["unidentified_motors_accepted"] = unidentified
            assert self.folder is not None
            try:
                write_meta(self.folder, self._meta)
            except OSError as exc:  # the disk failed: the probe's events say it, the session goes on
                _log.error(f"hiwalk-deploy: {self.folder / 'meta.json'}: cannot write ({exc.strerror or exc})")
        latched = latched_timeouts(self.infos)
        refusal = motor_refusal(self.infos, self.options.safety.max_temperature_c,
                                clear_timeouts=self.options.clear_timeouts)
        if refusal is not None:
            raise SessionError("hardware", refusal)
        bus.set_command_timeout(self.robot.can.command_timeout_ms)
        waited = 0.0
        while self.imu.latest() is None and waited < IMU_WAIT_S:
            clock.sleep(clock.period_s)
            bus.receive(0.0)  # the CAN IMU's frames are read by the bus
            waited += clock.period_s
        if self.imu.latest() is None:
            raise SessionError("hardware", f"IMU: no sample within {IMU_WAIT_S:g} s (robot.yaml imu: "
                                           f"{self.robot.imu.source} {self.robot.imu.device})")
        # Compile the policy's kernels now, not in the first walking cycle.
        self.policy(np.zeros(self.policy.metadata.obs_dim, np.float32))
        self.policy.reset()
        if latched:  # last, so that the motors' watchdog, armed by the STOP, is fed by the loop right after
            self.infos = clear_latched_timeouts(self, latched)
        if not self.options.lockstep:  # on the wall clock only: lockstep keeps no time
            self.realtime = go_real_time(self.robot, self.options, log)
            self._meta["realtime"] = self.realtime.record()
        self.loop.begin()

    def run(self) -> str:
        """Cycles until the session ends; the EXIT_CODES key for how it ended."""
        assert self.loop is not None
        return self.loop.run().value

    def close(self, code: str | None = None, message: str | None = None,
              signals: list[dict[str, Any]] | None = None) -> None:
        """Release everything; meta.json gets how the session ended (and the signals the process received).
        Safe after a partial open; a part that fails to close does not keep the others, or the run folder, from
        closing."""
        failures = []
        for part in (self.commands, self.imu, self.bus, self.mock):
            try:
                if part is not None:
                    part.close()
            except Exception as exc:
                failures.append(f"{type(part).__name__}.close: {exc!r}")
        if self.log is not None:
            for failure in failures:
                self.log.event(0.0, "close_failed", detail=failure)
            if message is not None:
                started = math.nan if self.loop is None else self.loop.started_at
                elapsed = 0.0 if math.isnan(started) else self.loop.clock.now() - started
                self.log.event(elapsed, "refused" if code in ("refused", "hardware", "usage") else "ended",
                               code=code, detail=message)
            self.log.close()
        if self.folder is not None and self._meta_written:
            self._meta.update(ended=time.strftime("%Y-%m-%dT%H:%M:%S%z"), exit=code,
                              exit_code=EXIT_CODES.get(code or ""), message=message, signals=signals or [])
            if self.loop is not None:
                transitions = [[t.source.value, t.target.value, t.event.value, t.time, t.cause]
                               for t in self.loop.machine.history]
                self._meta.update(timing=self.timing(), bus_stats=asdict(self.loop.bus.stats),
                                  transitions=transitions)
            if self.mock is not None:
                self._meta["mock_stats"] = asdict(self.mock.stats)
            if self.log is not None and self.log.failure is not None:
                self._meta["telemetry_failed"] = self.log.failure
            try:
                write_meta(self.folder, self._meta, reserve=0)
            except OSError as exc:
                _log.error(f"hiwalk-deploy: {self.folder / 'meta.json'}: cannot write the session's ending "
                           f"({exc.strerror or exc})")
        if self.realtime is not None:
            release(self.realtime)
            self.realtime = None
        if self._heap_frozen:
            gc.unfreeze()
            self._heap_frozen = False

    def safety_in_force(self) -> dict[str, Any]:
        """Every safety value this session runs with (printed at the start, recorded in meta.json)."""
        return safety_in_force(self.robot, self.safety, self.options.safety)

    def timing(self) -> dict[str, Any]:
        """The loop's timing summary; with the real-time mock also how far it fell behind the wall clock."""
        assert self.loop is not None
        summary: dict[str, Any] = self.loop.times.summary()
        if isinstance(self.clock, RealTimeClock) and self.mock is not None:
            summary["mock_behind_s"] = self.clock.stretched_s
        return summary


def safety_in_force(robot: Robot, layer: SafetyLayer, config: SafetyConfig) -> dict[str, Any]:
    """robot.yaml's and the safety layer's values, each checked against its safe range when it loaded."""
    balance = robot.stance_balance
    return {"policy_rate_hz": robot.policy_rate_hz, "command_timeout_ms": robot.can.command_timeout_ms,
            "max_motor_age_ms": round(layer.max_motor_age_s * 1e3, 3), **asdict(config),
            "command_limits": robot.command_limits,
            "stance_balance": None if balance is None else balance.model_dump()}


def clear_latched_timeouts(session: Session, latched: list[str]) -> dict[str, MotorInfo]:
    """--clear-timeouts: STOP (zero torque, as PASSIVE commands) acknowledges a latched command timeout; the
    probe that follows must find no fault at all. Its motor infos."""
    assert session.loop is not None and session.log is not None and session.bus is not None
    session.loop.bus.send(session.safety.passive())
    session.log.event(0.0, "timeouts_cleared", joints=latched)
    _log.info(f"hiwalk-deploy: --clear-timeouts: STOP sent to acknowledge the latched command timeout of "
              f"{', '.join(latched)}")
    try:
        infos = session.bus.probe(accept_unidentified=session.options.accept_unidentified_motors)
    except HalError as exc:
        raise SessionError("hardware", str(exc)) from None
    faulted = [f"{name}: {info.fault_text}" for name, info in infos.items() if info.fault]
    if faulted:
        raise SessionError("hardware", f"motor faults after --clear-timeouts: {'; '.join(faulted)}; "
                                       "power-cycle or reboot the motors before deploying")
    return infos


def go_real_time(robot: Robot, options: SessionOptions, log: RunLog) -> RealtimeGrant:
    """SCHED_FIFO, locked memory, a core (realtime.py); one line and an event say what was granted."""
    priority = robot.realtime_priority if options.realtime_priority is None else options.realtime_priority
    grant = acquire(RealtimeRequest(priority=priority, cpu=options.cpu))
    _log.info(f"hiwalk-deploy: {grant.line()}")
    log.event(0.0, "realtime", **grant.record())
    return grant


def run_to_end(session: Session) -> str:
    """Open, connect and run `session`, closing it whatever happens: how it ended (tests and benchmarks)."""
    try:
        session.open()
        session.connect()
        return session.run()
    finally:
        session.close("finished", None)
