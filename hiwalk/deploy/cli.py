"""hiwalk-deploy: run a trained policy on the Hi (SocketCAN) or on the MuJoCo mock (--mock, or hiwalk-mock).

    hiwalk-deploy --can can0,can1,can2,can3                 the robot
    hiwalk-deploy --can vcan0 --mock                        the mock, in real time, on a virtual bus
    hiwalk-deploy --interface udp_multicast --can 43113     hiwalk-mock in its own process, where there is no
                                                            SocketCAN (hiwalk-mock --interface udp_multicast ...)
    hiwalk-deploy --mock --lockstep --duration 15           as fast as the CPU allows (tests, quick checks)

Before anything moves: the policy's metadata is checked against the robot description, every motor must
answer the probe without a fault, and the IMU must deliver. Exit codes (EXIT_CODES): 0 the session ended as
planned (duration, operator), 1 an unexpected error (motors braked), 2 bad usage, 3 the policy or robot
description was refused, 4 the hardware check failed (no SocketCAN, a silent or faulted motor, no IMU), 5 the
safety layer tripped, 130 SIGINT (Ctrl-C), 143 SIGTERM. Every ending after the motors were reached is DAMP.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import time
import traceback
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from hiwalk.deploy.clock import ControlClock, LockstepClock, RealTimeClock
from hiwalk.deploy.commands import CommandError, CommandSource, KeyboardCommand, command_source
from hiwalk.deploy.loop import (
    COMMAND_RANGES,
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
from hiwalk.hal.bus import INTERFACES, REPLY_WINDOW_S, UDP_REPLY_TIMEOUT_S, MotorBus, expand_channels
from hiwalk.hal.errors import HalError
from hiwalk.hal.imu import CanImu, ImuSource, YesenseImu
from hiwalk.mock.robot import MockFaults, MockRobot
from hiwalk.observation import ObservationSpec, ObservationSpecError
from hiwalk.policy import OnnxPolicy, PolicyFileError, PolicyMismatchError, check_compatible
from hiwalk.robot import DEFAULT_ROBOT_DIR, Robot, RobotConfigError, load_robot

DEFAULT_POLICY = Path(__file__).resolve().parents[2] / "policies" / "hi_lstm.onnx"
EXIT_CODES = {"finished": 0, "error": 1, "usage": 2, "refused": 3, "hardware": 4, "safety": 5,
              "interrupt": 130, "terminate": 143}
_END_CODES = {EndReason.FINISHED: "finished", EndReason.SAFETY: "safety", EndReason.INTERRUPT: "interrupt",
              EndReason.TERMINATE: "terminate", EndReason.ERROR: "error"}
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
    runs: Path = DEFAULT_RUNS_DIR
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    loop: LoopConfig = field(default_factory=LoopConfig)
    mock_faults: MockFaults = field(default_factory=MockFaults)
    mock_initial: str = "standing"
    seed: int = 0


def _simulated_stamp(timestamp: float) -> float:
    """The in-process mock stamps its frames with simulated time, the clock the session runs on."""
    return timestamp


def check_policy(policy: OnnxPolicy, robot: Robot) -> ObservationSpec:
    """Robot hash, joint order, rate (check_compatible), then the observation layout this code builds."""
    check_compatible(policy.metadata, robot, policy.path)
    try:
        spec = ObservationSpec.from_dict(policy.metadata.observation)
    except ObservationSpecError as exc:
        raise PolicyMismatchError(f"{policy.path}: observation layout: {exc}") from None
    if spec.actor_dim != policy.metadata.obs_dim:
        raise PolicyMismatchError(f"{policy.path}: the network takes {policy.metadata.obs_dim} observations, "
                                  f"its layout {spec.layout} ({spec.actor_frames} x {spec.actor_frame_dim}) "
                                  f"builds {spec.actor_dim}")
    return spec


class Session:
    """One deploy session: everything `hiwalk-deploy` builds, in the order it needs it.

    `Session(options)` loads and checks (nothing opened yet); `open()` makes the run folder and opens the
    mock, the bus and the IMU; `connect()` probes the motors and starts the loop in PASSIVE; `loop.step()` or
    `run()` drive it; `close()` releases everything. Each step raises SessionError on a refusal.
    """

    def __init__(self, options: SessionOptions) -> None:
        self.options = options
        try:
            self.robot = load_robot(options.robot)
        except RobotConfigError as exc:
            raise SessionError("refused", str(exc)) from None
        try:
            self.policy = OnnxPolicy(options.policy)
            self.spec = check_policy(self.policy, self.robot)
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
            "policy": options.policy, "policy_metadata": asdict(self.policy.metadata),
            "options": {"can": options.can, "interface": self.interface, "channels": self.channels,
                        "command": options.command, "mock": options.mock, "lockstep": options.lockstep,
                        "one_to_many": options.one_to_many},
            "safety": asdict(options.safety), "loop": asdict(options.loop),
            "joint_names": robot.joint_names, "policy_joint_names": robot.policy_joint_names,
            "states": [s.value for s in STATES], "modes": [m.value for m in MODES],
            "trip_causes": [None if c is None else c.value for c in TRIP_CAUSES],
        }
        write_meta(self.folder, self._meta)
        period = 1.0 / robot.policy_rate_hz
        if options.mock:
            self.mock = MockRobot(robot, interface=self.interface, channels=self.channels,
                                  faults=options.mock_faults, seed=options.seed, initial=options.mock_initial)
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
        schedule = Schedule(passive_s=options.passive_time, stand_s=options.stand_time)
        ranges = {k: v for k, v in self.policy.metadata.commands.items() if k in COMMAND_RANGES}
        driver = PolicyDriver(robot, self.policy, self.spec)
        self.loop = DeployLoop(robot, driver, SafeBus(self.bus), self.imu, self.safety, self.clock,
                               self.commands, self.log, schedule, options.loop, ranges)

    def connect(self) -> None:
        """Every motor answers, none reports a fault or a temperature over the limit, the IMU delivers;
        then the command timeout is set and the loop starts in PASSIVE."""
        assert self.bus is not None and self.clock is not None and self.log is not None
        assert self.imu is not None and self.loop is not None
        bus, clock, log = self.bus, self.clock, self.log
        try:
            self.infos = bus.probe()
        except HalError as exc:
            raise SessionError("hardware", str(exc)) from None
        log.event(0.0, "probe", motors={name: {"port": i.port, "id": i.motor_id, "model": i.model,
                                               "firmware": str(i.firmware), "hardware": str(i.hardware),
                                               "fault": i.fault, "temperature": i.temperature}
                                        for name, i in self.infos.items()})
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
    previous: dict[int, Any] = {}
    try:
        session = Session(options)
        session.open()
        session.connect()
        loop = session.loop
        assert loop is not None
        previous = _install_signals(loop)
        print(f"hiwalk-deploy: {session.robot.name} on {session.interface} "
              f"{', '.join(f'{p}={c}' for p, c in session.channels.items())}"
              f"{' (mock, lockstep)' if options.lockstep else ' (mock, real time)' if options.mock else ''};"
              f" run folder {session.folder}", file=sys.stdout)
        if isinstance(session.commands, KeyboardCommand):
            print("keys: " + ", ".join(f"{'space' if k == ' ' else k} {what}"
                                       for k, what in KeyboardCommand.KEYS.items()), file=sys.stdout)
        code = session.run()
        message = next((t.cause for t in reversed(loop.machine.history) if t.target is State.DAMP), None)
    except SessionError as exc:
        code, message = exc.code, str(exc)
    except KeyboardInterrupt:
        code, message = "interrupt", "interrupted before the motors were reached"
    except Exception as exc:  # a bug, not bad input: one line here, the traceback in the run's events
        code, message = "error", f"unexpected {type(exc).__name__}: {exc}"
        if session is not None and session.log is not None:
            session.log.event(0.0, "exception", detail=message, traceback=traceback.format_exc())
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        if session is not None:
            session.close(code, message)
    if code in ("refused", "hardware", "usage", "error") and message:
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


def _install_signals(loop: DeployLoop) -> dict[int, Any]:
    """SIGINT / SIGTERM: DAMP and end; SIGUSR1: walk; SIGUSR2: stand (operator transitions from a script)."""
    actions = {
        signal.SIGINT: (Event.DAMP, "SIGINT (Ctrl-C)", EndReason.INTERRUPT),
        signal.SIGTERM: (Event.DAMP, "SIGTERM", EndReason.TERMINATE),
        signal.SIGUSR1: (Event.WALK, "SIGUSR1", EndReason.FINISHED),
        signal.SIGUSR2: (Event.STAND, "SIGUSR2", EndReason.FINISHED),
    }
    previous = {}
    for signum, (event, cause, reason) in actions.items():
        previous[signum] = signal.signal(signum, lambda *_, e=event, c=cause, r=reason: loop.request(e, c, r))
    return previous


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
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"expected seconds >= 0, got {text!r}")
    return value


def _schedule_time(given: float | _Manual | None, default: float | None, keyboard: bool) -> float | None:
    """Not given: the default, or manual with the keyboard."""
    if given is None:
        return None if keyboard else default
    return None if given is MANUAL else given  # type: ignore[return-value]


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}")
    return value


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="hiwalk-deploy", description=__doc__.split("\n")[0].split(": ", 1)[1],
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
    p.add_argument("--duration", type=_positive,
                   help="end the session after this many seconds (walking: zero command first), then DAMP")
    p.add_argument("--passive-time", type=_seconds_or_manual,
                   help="zero torque this long before the ramp; 'manual': key r "
                        f"(default {Schedule.passive_s:g}; keyboard: manual)")
    p.add_argument("--stand-time", type=_seconds_or_manual,
                   help="stand this long before walking; 'manual': key g or SIGUSR1 "
                        f"(default {Schedule.stand_s:g}; keyboard: manual)")
    p.add_argument("--max-tilt", type=float, default=SafetyConfig.max_tilt_rad, help="tilt trip (rad)")
    p.add_argument("--runs", type=Path, default=DEFAULT_RUNS_DIR, help="where run folders go")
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
        runs=args.runs, safety=safety, loop=replace(defaults.loop, duration_s=args.duration),
    )
    return run_session(options)


if __name__ == "__main__":
    sys.exit(main())
