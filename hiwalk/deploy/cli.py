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
firmware or model differs from robot.yaml, no IMU), 5 the safety layer tripped, 129 SIGHUP (or the keyboard's
terminal closed), 130 SIGINT (Ctrl-C), 131 SIGQUIT, 143 SIGTERM. Every ending after the motors were reached is
DAMP; a normal one (the duration, the script's end, key x, any of those signals) brings the robot to rest first
and holds it there (--rest-time) until it is released: a braked Hi falls (docs/deploy.md, "Ending a session").
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import re
import sys
import traceback
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

from hiwalk.cli_args import (
    OneLineParser,
    add_robot_option,
    add_verbosity,
    in_range,
    parse_command_line,
    positive_seconds,
)
from hiwalk.deploy.command_names import DEFAULT_MAPPING, EXCITATION_S, OPERATOR_SOURCES, SIGNALS, shipped_mappings
from hiwalk.deploy.safety_config import SAFE_RANGES, SafetyConfig
from hiwalk.deploy.state_machine import Event, ExitCode, Schedule, State
from hiwalk.hal.interfaces import INTERFACES
from hiwalk.mock.poses import INITIAL_POSES
from hiwalk.outputs import DEPLOY_RUNS_DIR
from hiwalk.shipped import DEFAULT_POLICY
from hiwalk.terrain.option import SPEC_HELP, terrain_option

# The session (Pinocchio, onnxruntime, python-can, pydantic) loads in the functions that run one, after the
# arguments: --help and a usage error take a fraction of a second, on the robot's small board too.
if TYPE_CHECKING:
    from hiwalk.deploy.loop import DeployLoop
    from hiwalk.deploy.session import Session, SessionOptions

log = logging.getLogger("hiwalk.deploy.cli")  # by name: the module also runs as __main__
MOCK_BEHIND_NOTICE_S = 0.1  # below this the mock kept real time, near enough


def run_session(options: SessionOptions) -> int:
    """The whole command: refuse, or connect and run; always ends with the motors braked once reached."""
    from hiwalk.deploy.session import EXIT_CODES, Session, SessionError
    from hiwalk.deploy.signals import END_CODES, SignalInterrupt, SignalLatch, SignalRequests

    session: Session | None = None
    code, message = "error", None
    signals = SignalLatch()  # from the first moment: a signal is latched, read between steps (signals.py)
    try:
        session = Session(options)
        signals.check()
        session.open()
        signals.check()
        session.connect()
        signals.check()
        loop = session.loop
        assert loop is not None
        loop.commands = SignalRequests(loop.commands, signals)
        log.info(f"hiwalk-deploy: {session.robot.name} on {session.interface} "
              f"{', '.join(f'{p}={c}' for p, c in session.channels.items())}"
              f"{' (mock, lockstep)' if options.lockstep else ' (mock, real time)' if options.mock else ''};"
              f" policy {options.policy} (network sha256 {session.policy.metadata.network_sha256});"
              f" run folder {session.folder}")
        log.info("hiwalk-deploy: safety in force: " + ", ".join(f"{k} {json.dumps(v)}"
                                                             for k, v in session.safety_in_force().items()))
        if (controls := session.commands.controls()) is not None:
            log.info(controls)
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
        signals.close()  # closing must finish: a signal from here on is recorded, not acted on
        try:
            if session is not None:
                session.close(code, message, signals=signals.received)
        finally:
            signals.restore()
    if message and code in ("refused", "hardware", "usage", "error", *END_CODES.values()):
        log.error(f"hiwalk-deploy: {message}")
    if session is not None and session.loop is not None:
        summary = session.timing()
        if summary.get("mock_behind_s", 0.0) > MOCK_BEHIND_NOTICE_S:
            log.info(f"hiwalk-deploy: this machine simulated the mock slower than real time: it fell "
                  f"{summary['mock_behind_s']:.1f} s behind the wall clock (deadlines and jitter exclude the "
                  f"simulator's time)")
        stats = session.loop.bus.stats
        wire = {name: getattr(stats, name) for name in ("lost", "late", "duplicates", "implausible", "rejected")}
        log.info(f"hiwalk-deploy: ended ({code}, exit {EXIT_CODES[code]}): {message or 'no message'}; "
              f"{json.dumps({k: round(v, 3) if isinstance(v, float) else v for k, v in summary.items()})}; "
              f"replies {json.dumps(wire)}")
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
    """hiwalk-deploy's arguments."""
    p = OneLineParser(prog="hiwalk-deploy", description=__doc__.split("\n")[0].split(": ", 1)[1],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog="\n".join(__doc__.split("\n")[1:]))
    p.add_argument("--policy", type=Path, default=DEFAULT_POLICY,
                   help=f"ONNX policy (default {DEFAULT_POLICY})")
    add_robot_option(p)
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
                        "vx, vy, wz; time from the start of walking), 'keyboard' or 'gamepad'")
    p.add_argument("--gamepad", metavar="DEVICE",
                   help="with --command gamepad: the pad's evdev node (/dev/input/eventN; default: the first "
                        "gamepad found), or a recorded stream to replay (a run's events.jsonl)")
    p.add_argument("--gamepad-mapping", metavar="NAME|FILE", default=DEFAULT_MAPPING,
                   help=f"with --command gamepad: {', '.join(shipped_mappings())} or a mapping file "
                        f"(default {DEFAULT_MAPPING}; docs/deploy.md)")
    p.add_argument("--mock", action="store_true", help="run the MuJoCo mock robot in this process")
    p.add_argument("--lockstep", action="store_true", help="with --mock: simulated time, as fast as possible")
    p.add_argument("--terrain", type=terrain_option, metavar="SPEC", help=f"with --mock: its ground, {SPEC_HELP}")
    p.add_argument("--initial", choices=INITIAL_POSES, default="standing",
                   help="with --mock: how the simulated robot starts (hanging: the pelvis held in the air)")
    p.add_argument("--actuators", type=Path, metavar="FILE",
                   help="with --mock: the simulated motors' model (YAML: armature, damping, frictionloss, gain "
                        "scales, delay, torque-speed envelope per motor model or joint; hiwalk-sysid's "
                        "identified.yaml; default robot.yaml's)")
    p.add_argument("--excite", nargs="?", const="multisine", choices=SIGNALS,
                   help="system identification, the robot hung: the joints follow a multisine (default) or "
                        "chirps around the default pose instead of the policy, then rest (docs/sysid.md)")
    p.add_argument("--excite-time", type=positive_seconds, default=EXCITATION_S,
                   help=f"with --excite: seconds of excitation (default {EXCITATION_S:g})")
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
    lowest_tilt, highest_tilt = SAFE_RANGES["max_tilt_rad"]
    p.add_argument("--max-tilt", type=in_range(lowest_tilt, highest_tilt, "radians", low_open=False),
                   default=SafetyConfig.max_tilt_rad,
                   help=f"tilt trip (rad, {lowest_tilt:g} to {highest_tilt:g}: tilted further the robot is falling "
                        f"whatever is done; default {SafetyConfig.max_tilt_rad:g})")
    p.add_argument("--policy-digest", type=_sha256, metavar="SHA256",
                   help="refuse any policy whose network sha256 is not this one (robot.yaml policy_digests "
                        "pins the allowed ones for the robot)")
    p.add_argument("--runs", type=Path, default=DEPLOY_RUNS_DIR, help="where run folders go")
    p.add_argument("--accept-unidentified-motors", action="store_true",
                   help="let motors move whose firmware answers state requests but reports no firmware version "
                        "or model (recorded in the run folder); a wrong model or firmware is refused regardless")
    p.add_argument("--clear-timeouts", action="store_true",
                   help="motors whose only fault is the command timeout latched by the last session get a STOP "
                        "(zero torque), which acknowledges it, and are probed again; any other fault still refuses")
    p.add_argument("--realtime-priority", type=int, choices=range(99), metavar="0..98",
                   help="SCHED_FIFO priority of the loop (default robot.yaml control.realtime_priority; 0: the "
                        "default scheduler); memory is locked with it; not asked for with --lockstep")
    p.add_argument("--cpu", type=int, metavar="N", help="pin the loop to this core (e.g. one isolcpus= keeps free)")
    return add_verbosity(p)


def main(argv: list[str] | None = None) -> int:
    """hiwalk-deploy: one session on the robot or the mock; returns the exit code of its ending."""
    try:
        args = parse_command_line(parser(), argv)
    except SystemExit as exc:  # argparse has printed the usage line
        return ExitCode.USAGE if exc.code else 0
    from hiwalk.deploy.excitation import ExcitationConfig
    from hiwalk.deploy.gamepad import GamepadOptions
    from hiwalk.deploy.session import SessionOptions

    keyboard = args.command in OPERATOR_SOURCES  # an operator at the keys or the pad takes the manual steps
    defaults = SessionOptions()
    try:
        safety = replace(defaults.safety, max_tilt_rad=args.max_tilt)
    except ValueError as exc:
        log.error(f"hiwalk-deploy: --max-tilt: {exc}")
        return ExitCode.USAGE
    options = SessionOptions(
        policy=args.policy, robot=args.robot, can=args.can, interface=args.interface, imu=args.imu,
        command=args.command, gamepad=GamepadOptions(args.gamepad, args.gamepad_mapping), mock=args.mock,
        lockstep=args.lockstep, one_to_many=args.one_to_many,
        passive_time=_schedule_time(args.passive_time, defaults.passive_time, keyboard),
        stand_time=_schedule_time(args.stand_time, defaults.stand_time, keyboard),
        rest_time=_schedule_time(args.rest_time, defaults.rest_time, keyboard),
        runs=args.runs, policy_digest=args.policy_digest, safety=safety,
        loop=replace(defaults.loop, duration_s=args.duration),
        accept_unidentified_motors=args.accept_unidentified_motors, mock_terrain=args.terrain,
        realtime_priority=args.realtime_priority, cpu=args.cpu, clear_timeouts=args.clear_timeouts,
        mock_initial=args.initial, mock_actuators=args.actuators,
        excite=None if args.excite is None else ExcitationConfig(signal=args.excite, duration_s=args.excite_time),
    )
    return run_session(options)


if __name__ == "__main__":
    sys.exit(main())
