"""hiwalk-deploy: run a trained policy on the Hi (SocketCAN) or on the MuJoCo mock (--mock, or hiwalk-mock).

    hiwalk-deploy --can can0,can1,can2,can3                 the robot
    hiwalk-deploy --can vcan0 --mock                        the mock, in real time, on a virtual bus
    hiwalk-deploy --interface udp_multicast --can 43113     hiwalk-mock in its own process, where there is no
                                                            SocketCAN (hiwalk-mock --interface udp_multicast ...)
    hiwalk-deploy --mock --lockstep --duration 15           as fast as the CPU allows (tests, quick checks)

Before anything moves: the policy's metadata is checked against the robot description, every motor must
answer the probe without a fault, and the IMU must deliver. Exit codes (EXIT_CODES): 0 the session ended as
planned (duration, operator), 1 an unexpected error (motors braked), 2 bad usage, 3 the policy or robot
description was refused, 4 the hardware check failed (no SocketCAN, a silent or faulted motor, a motor whose
firmware or model differs from robot.yaml, no IMU), 5 the safety layer tripped, 130 SIGINT (Ctrl-C),
143 SIGTERM. Every ending after the motors were reached is DAMP; a normal one (the duration, the script's end,
key x, SIGINT, SIGTERM) brings the robot to rest first and holds it there (--rest-time) until it is released: a
braked Hi falls (docs/deploy.md, "Ending a session").
"""

from __future__ import annotations

import argparse
import json
import math
import re
import signal
import sys
import time
import traceback
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from hiwalk.cli_args import OneLineParser, in_range, positive_seconds
from hiwalk.deploy.clock import ControlClock, LockstepClock, RealTimeClock
from hiwalk.deploy.commands import CommandError, CommandSource, KeyboardCommand, command_source
from hiwalk.deploy.loop import (
    MODES,
    STATES,
    TRIP_CAUSES,
    DeployLoop,
    LoopConfig,
    PolicyDriver,
    cycle_fields,
)
from hiwalk.deploy.safety import SafeBus, SafetyConfig, SafetyLayer
from hiwalk.deploy.state_machine import EndReason, Event, Schedule, State
from hiwalk.deploy.telemetry import (
    CAN_LOG_FILE,
    DEFAULT_RUNS_DIR,
    CanTrafficLog,
    RunLog,
    new_run_folder,
    write_meta,
)
from hiwalk.extras import missing_extra
from hiwalk.hal.bus import INTERFACES, REPLY_WINDOW_S, UDP_REPLY_TIMEOUT_S, MotorBus, expand_channels
from hiwalk.hal.errors import HalError
from hiwalk.hal.imu import CanImu, ImuSource, YesenseImu
from hiwalk.model_check import check_mjcf, check_urdf
from hiwalk.observation import ObservationSpec
from hiwalk.policy import OnnxPolicy, PolicyFileError, PolicyMismatchError, check_deployable
from hiwalk.robot import DEFAULT_ROBOT_DIR, Robot, RobotConfigError, load_robot
from hiwalk.shipped import POLICIES

if TYPE_CHECKING:  # the mock loads MuJoCo: imported with --mock only, never on the robot
    from hiwalk.mock.firmware import FirmwareIdentity
    from hiwalk.mock.robot import MockFaults, MockRobot

DEFAULT_POLICY = POLICIES / "hi_lstm.onnx"
EXIT_CODES = {"finished": 0, "error": 1, "usage": 2, "refused": 3, "hardware": 4, "safety": 5,
              "interrupt": 130, "terminate": 143}
_END_CODES = {EndReason.FINISHED: "finished", EndReason.SAFETY: "safety", EndReason.INTERRUPT: "interrupt",
              EndReason.TERMINATE: "terminate", EndReason.ERROR: "error"}
MAX_TILT_LIMIT_RAD = 1.0  # 57 degrees: a trip later than this brakes a robot already on its way to the floor
IMU_WAIT_S = 0.5  # the first IMU sample must come within this
MOCK_BEHIND_NOTICE_S = 0.1  # below this the mock kept real time, near enough


class SessionError(Exception):
    """A session that cannot start; `code` is a key of EXIT_CODES."""

    def __init__(self, code: str, message: str) -> None:
        super().__init__(message)
        self.code = code


@dataclass
class SessionOptions:
    policy: Path = DEFAULT_POLICY
    robot: Path = DEFAULT_ROBOT_DIR
    can: str | None = None  # --can text; None: robot.yaml's port names
    interface: str | None = None  # None: virtual with the mock, else socketcan
    imu: str | None = None  # None: the mock's CAN frames with the mock or on UDP, else robot.yaml's
    command: str = "0,0,0"
    mock: bool = False
    lockstep: bool = False
    one_to_many: bool = False
    passive_time: float | None = Schedule.passive_s
    stand_time: float | None = Schedule.stand_s
    rest_time: float | None = Schedule.rest_s
    runs: Path = DEFAULT_RUNS_DIR
    policy_digest: str | None = None  # --policy-digest: the network sha256 this session may run
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    loop: LoopConfig = field(default_factory=LoopConfig)
    mock_faults: MockFaults | None = None  # None: none injected
    mock_initial: str = "standing"
    mock_identities: dict[str, FirmwareIdentity] = field(default_factory=dict)  # joint -> what its motor reports
    seed: int = 0
    accept_unidentified_motors: bool = False  # motors whose firmware reports no version or model may move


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
            self.robot = load_robot(options.robot, check_models=False)
            check_urdf(self.robot)
            if options.mock:
                check_mjcf(self.robot)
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
        try:
            self.channels = (expand_channels(self.robot, options.can) if options.can is not None
                             else {port: port for port in self.robot.can.ports})
        except HalError as exc:
            raise SessionError("usage", str(exc)) from None
        self.interface = options.interface or ("virtual" if options.mock else "socketcan")
        if self.interface not in INTERFACES:
            raise SessionError("usage", f"--interface {self.interface}: expected one of "
                                        f"{', '.join(INTERFACES)}")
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

    # ----------------------------------------------------------------------------------------------------
    def open(self) -> None:
        options, robot = self.options, self.robot
        try:
            self.commands = command_source(options.command)
        except CommandError as exc:
            raise SessionError("usage", str(exc)) from None
        try:
            self.folder = new_run_folder(options.runs)
        except OSError as exc:
            raise SessionError("usage", f"--runs {options.runs}: cannot make a run folder ({exc})") from None
        self.log = RunLog(self.folder, cycle_fields(len(robot.joints), len(robot.policy_joints)))
        self._meta = {
            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "robot": robot.name,
            "robot_dir": robot.directory, "description_hash": robot.description_hash,
            "policy": options.policy, "policy_sha256": self.policy.metadata.network_sha256,
            "policy_metadata": asdict(self.policy.metadata),
            "options": {"can": options.can, "interface": self.interface, "channels": self.channels,
                        "command": options.command, "mock": options.mock, "lockstep": options.lockstep,
                        "one_to_many": options.one_to_many,
                        "accept_unidentified_motors": options.accept_unidentified_motors},
            "safety": asdict(options.safety), "loop": asdict(options.loop),
            "joint_names": robot.joint_names, "policy_joint_names": robot.policy_joint_names,
            "states": [s.value for s in STATES], "modes": [m.value for m in MODES],
            "trip_causes": [None if c is None else c.value for c in TRIP_CAUSES],
        }
        write_meta(self.folder, self._meta)
        period = 1.0 / robot.policy_rate_hz
        if options.mock:
            from hiwalk.mock.robot import MockRobot

            self.mock = MockRobot(robot, interface=self.interface, channels=self.channels,
                                  faults=options.mock_faults, seed=options.seed, initial=options.mock_initial,
                                  identities=options.mock_identities)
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
        driver = PolicyDriver(robot, self.policy, self.spec)
        self.loop = DeployLoop(robot, driver, SafeBus(self.bus), self.imu, self.safety, self.clock,
                               self.commands, self.log, schedule, options.loop)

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
        unidentified = [name for name, info in self.infos.items() if not info.identified]
        if unidentified:
            # The operator's override, on record where the run is judged later.
            log.event(0.0, "unidentified_motors_accepted", joints=unidentified)
            self._meta["unidentified_motors_accepted"] = unidentified
            assert self.folder is not None
            write_meta(self.folder, self._meta)
        faulted = [f"{name}: {info.fault_text}" for name, info in self.infos.items() if info.fault]
        if faulted:
            raise SessionError("hardware", f"motor faults before start: {'; '.join(faulted)}; clear them "
                                           "(power-cycle or reboot the motors) before deploying")
        limit = self.options.safety.max_temperature_c
        hot = [f"{name} {info.temperature:.1f} C" for name, info in self.infos.items()
               if info.temperature > limit]
        if hot:
            raise SessionError("hardware", f"motors over {limit:g} C before start: {', '.join(hot)}")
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
        self.loop.begin()

    def run(self) -> str:
        """Cycles until the session ends; the EXIT_CODES key for how it ended."""
        assert self.loop is not None
        return _END_CODES[self.loop.run()]

    def close(self, code: str | None = None, message: str | None = None) -> None:
        """Release everything; meta.json gets how the session ended. Safe after a partial open; a part that
        fails to close does not keep the others, or the run folder, from closing."""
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
        if self.folder is not None:
            self._meta.update(ended=time.strftime("%Y-%m-%dT%H:%M:%S%z"), exit=code,
                              exit_code=EXIT_CODES.get(code or ""), message=message)
            if self.loop is not None:
                transitions = [[t.source.value, t.target.value, t.event.value, t.time, t.cause]
                               for t in self.loop.machine.history]
                self._meta.update(timing=self.timing(), bus_stats=asdict(self.loop.bus.stats),
                                  transitions=transitions)
            if self.mock is not None:
                self._meta["mock_stats"] = asdict(self.mock.stats)
            write_meta(self.folder, self._meta)


    def timing(self) -> dict[str, Any]:
        """The loop's timing summary; with the real-time mock also how far it fell behind the wall clock."""
        assert self.loop is not None
        summary: dict[str, Any] = self.loop.times.summary()
        if isinstance(self.clock, RealTimeClock) and self.mock is not None:
            summary["mock_behind_s"] = self.clock.stretched_s
        return summary


def run_session(options: SessionOptions) -> int:
    """The whole command: refuse, or connect and run; always ends with the motors braked once reached."""
    session: Session | None = None
    code, message = "error", None
    signals = SignalRoute()
    try:
        session = Session(options)
        session.open()
        session.connect()
        loop = session.loop
        assert loop is not None
        signals.to_loop(loop)
        print(f"hiwalk-deploy: {session.robot.name} on {session.interface} "
              f"{', '.join(f'{p}={c}' for p, c in session.channels.items())}"
              f"{' (mock, lockstep)' if options.lockstep else ' (mock, real time)' if options.mock else ''};"
              f" policy {options.policy} (network sha256 {session.policy.metadata.network_sha256});"
              f" run folder {session.folder}", file=sys.stdout)
        if isinstance(session.commands, KeyboardCommand):
            print("keys: " + ", ".join(f"{'space' if k == ' ' else k} {what}"
                                       for k, what in KeyboardCommand.KEYS.items()), file=sys.stdout)
        code = session.run()
        message = _ending_message(loop)
    except SessionError as exc:
        code, message = exc.code, str(exc)
    except SignalInterrupt as exc:
        code, message = exc.code, f"{exc.name} before the motors were driven: nothing moved"
    except KeyboardInterrupt:
        code, message = "interrupt", "interrupted before the motors were driven: nothing moved"
    except Exception as exc:  # a bug, not bad input: one line here, the traceback in the run's events
        code, message = "error", f"unexpected {type(exc).__name__}: {exc}"
        if session is not None and session.log is not None:
            session.log.event(0.0, "exception", detail=message, traceback=traceback.format_exc())
    finally:
        signals.defer()  # closing must finish: a signal from here on is ignored
        try:
            if session is not None:
                session.close(code, message)
        finally:
            signals.restore()
    if code in ("refused", "hardware", "usage", "error", "interrupt", "terminate") and message:
        print(f"hiwalk-deploy: {message}", file=sys.stderr)
    if session is not None and session.loop is not None:
        summary = session.timing()
        if summary.get("mock_behind_s", 0.0) > MOCK_BEHIND_NOTICE_S:
            print(f"hiwalk-deploy: this machine simulated the mock slower than real time: it fell "
                  f"{summary['mock_behind_s']:.1f} s behind the wall clock (deadlines and jitter exclude the "
                  f"simulator's time)", file=sys.stdout)
        stats = session.loop.bus.stats
        wire = {name: getattr(stats, name) for name in ("lost", "late", "duplicates", "implausible", "rejected")}
        print(f"hiwalk-deploy: ended ({code}, exit {EXIT_CODES[code]}): {message or 'no message'}; "
              f"{json.dumps({k: round(v, 3) if isinstance(v, float) else v for k, v in summary.items()})}; "
              f"replies {json.dumps(wire)}", file=sys.stdout)
    return EXIT_CODES[code]


def _ending_message(loop: DeployLoop) -> str | None:
    """Why the session ended: the cause of DAMP, after the cause of a normal end that came to rest first."""
    history = loop.machine.history
    damp = next((t.cause for t in reversed(history) if t.target is State.DAMP), None)
    end = next((t.cause for t in history if t.event is Event.END and t.target is not State.DAMP), None)
    if end is None:
        return damp
    rested = any(t.target is State.REST for t in history)
    return f"{end}; came to rest, then {damp}" if rested else f"{end}; while coming to rest: {damp}"


_SIGNAL_ENDS = {signal.SIGINT: ("SIGINT (Ctrl-C)", EndReason.INTERRUPT),
                signal.SIGTERM: ("SIGTERM", EndReason.TERMINATE)}


class SignalInterrupt(KeyboardInterrupt):
    """SIGINT or SIGTERM before the loop runs: abandons connecting (nothing has been driven yet)."""

    def __init__(self, signum: int) -> None:
        self.name = signal.Signals(signum).name
        self.code = "terminate" if signum == signal.SIGTERM else "interrupt"
        super().__init__(self.name)


class SignalRoute:
    """Where SIGINT / SIGTERM (and SIGUSR1 / SIGUSR2) go during a session, from the first moment.

    Before the loop runs, SIGINT / SIGTERM abandon the start (SignalInterrupt). Once it runs (`to_loop`), they
    end the session as the operator would: the first brings the robot to rest, a second releases it (DAMP);
    SIGUSR1 walks and SIGUSR2 stands. While the session closes (`defer`) they are ignored, so that the run
    folder is closed whole (the loop has braked the motors by then). `restore` puts the previous handlers back.
    """

    def __init__(self) -> None:
        self._previous = {signum: signal.signal(signum, self._abandon) for signum in _SIGNAL_ENDS}

    @staticmethod
    def _abandon(signum: int, frame: object) -> None:
        raise SignalInterrupt(signum)

    def to_loop(self, loop: DeployLoop) -> None:
        requests = {**{signum: (Event.END, *end) for signum, end in _SIGNAL_ENDS.items()},
                    signal.SIGUSR1: (Event.WALK, "SIGUSR1", EndReason.FINISHED),
                    signal.SIGUSR2: (Event.STAND, "SIGUSR2", EndReason.FINISHED)}
        for signum, (event, cause, reason) in requests.items():
            previous = signal.signal(signum, lambda *_, e=event, c=cause, r=reason: loop.request(e, c, r))
            self._previous.setdefault(signum, previous)

    def defer(self) -> None:
        for signum in self._previous:
            signal.signal(signum, signal.SIG_IGN)

    def restore(self) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)


class _Manual:
    """--passive-time / --stand-time manual: the operator takes that step (key or signal)."""


MANUAL = _Manual()


def _seconds_or_manual(text: str) -> float | _Manual:
    if text == "manual":
        return MANUAL
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds or 'manual', got {text!r}") from None
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"expected a finite number of seconds >= 0 or 'manual', got {text!r}")
    return value


def _schedule_time(given: float | _Manual | None, default: float | None, keyboard: bool) -> float | None:
    """Not given: the default, or manual with the keyboard."""
    if given is None:
        return None if keyboard else default
    return None if given is MANUAL else given  # type: ignore[return-value]


def _sha256(text: str) -> str:
    if not re.fullmatch(r"[0-9a-f]{64}", text):
        raise argparse.ArgumentTypeError(f"expected 64 lowercase hex digits (the network sha256 hiwalk-deploy "
                                         f"prints), got {text!r}")
    return text


def parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="hiwalk-deploy", description=__doc__.split("\n")[0].split(": ", 1)[1],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog="\n".join(__doc__.split("\n")[1:]))
    p.add_argument("--policy", type=Path, default=DEFAULT_POLICY,
                   help=f"ONNX policy (default {DEFAULT_POLICY})")
    p.add_argument("--robot", type=Path, default=DEFAULT_ROBOT_DIR, help="robot description directory")
    p.add_argument("--can", metavar="CHANNELS",
                   help="CAN interfaces: one per robot.yaml port (can0,can1,can2,can3), port=channel pairs, "
                        "or one numbered name for consecutive ones (vcan0 = vcan0..vcan3); "
                        "default: robot.yaml's port names")
    p.add_argument("--interface", choices=INTERFACES,
                   help="python-can interface (default: socketcan, virtual with --mock; udp_multicast: "
                        "hiwalk-mock in another process on this host)")
    p.add_argument("--imu", choices=("can", "yesense"),
                   help="IMU source (default: the mock's CAN frames with --mock or udp_multicast, else robot.yaml "
                        "imu.source)")
    p.add_argument("--command", default="0,0,0",
                   help="velocity command: vx,vy,wz (m/s, m/s, rad/s), a script (.yaml/.csv rows of time, "
                        "vx, vy, wz; time from the start of walking), or 'keyboard'")
    p.add_argument("--mock", action="store_true", help="run the MuJoCo mock robot in this process")
    p.add_argument("--lockstep", action="store_true", help="with --mock: simulated time, as fast as possible")
    p.add_argument("--one-to-many", action="store_true", help="one MIT frame per six motors (fewer frames)")
    p.add_argument("--duration", type=positive_seconds,
                   help="end the session after this many seconds: come to rest (zero command, sit down, "
                        "hold), then DAMP")
    p.add_argument("--passive-time", type=_seconds_or_manual,
                   help="zero torque this long before the ramp; 'manual': key r "
                        f"(default {Schedule.passive_s:g}; keyboard: manual)")
    p.add_argument("--stand-time", type=_seconds_or_manual,
                   help="stand this long before walking; 'manual': key g or SIGUSR1 "
                        f"(default {Schedule.stand_s:g}; keyboard: manual)")
    p.add_argument("--rest-time", type=_seconds_or_manual,
                   help="at the end, hold the rest pose this long before the motors brake (a braked robot "
                        "falls: support it first); 'manual': until key x, a second Ctrl-C or SIGTERM "
                        f"(default {Schedule.rest_s:g}; keyboard: manual)")
    p.add_argument("--max-tilt", type=in_range(0.0, MAX_TILT_LIMIT_RAD, "radians"), default=SafetyConfig.max_tilt_rad,
                   help=f"tilt trip (rad, at most {MAX_TILT_LIMIT_RAD:g}: tilted further the robot is falling "
                        f"whatever is done; default {SafetyConfig.max_tilt_rad:g})")
    p.add_argument("--policy-digest", type=_sha256, metavar="SHA256",
                   help="refuse any policy whose network sha256 is not this one (robot.yaml policy_digests "
                        "pins the allowed ones for the robot)")
    p.add_argument("--runs", type=Path, default=DEFAULT_RUNS_DIR, help="where run folders go")
    p.add_argument("--accept-unidentified-motors", action="store_true",
                   help="let motors move whose firmware answers state requests but reports no firmware version "
                        "or model (recorded in the run folder); a wrong model or firmware is refused regardless")
    return p


def main(argv: list[str] | None = None) -> int:
    try:
        args = parser().parse_args(argv)
    except SystemExit as exc:  # argparse has printed the usage line
        return EXIT_CODES["usage"] if exc.code else 0
    keyboard = args.command == "keyboard"
    defaults = SessionOptions()
    try:
        safety = replace(defaults.safety, max_tilt_rad=args.max_tilt)
    except ValueError as exc:
        print(f"hiwalk-deploy: --max-tilt: {exc}", file=sys.stderr)
        return EXIT_CODES["usage"]
    options = SessionOptions(
        policy=args.policy, robot=args.robot, can=args.can, interface=args.interface, imu=args.imu,
        command=args.command, mock=args.mock, lockstep=args.lockstep, one_to_many=args.one_to_many,
        passive_time=_schedule_time(args.passive_time, defaults.passive_time, keyboard),
        stand_time=_schedule_time(args.stand_time, defaults.stand_time, keyboard),
        rest_time=_schedule_time(args.rest_time, defaults.rest_time, keyboard),
        runs=args.runs, policy_digest=args.policy_digest, safety=safety,
        loop=replace(defaults.loop, duration_s=args.duration),
        accept_unidentified_motors=args.accept_unidentified_motors,
    )
    return run_session(options)


if __name__ == "__main__":
    sys.exit(main())
