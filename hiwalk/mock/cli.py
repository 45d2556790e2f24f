"""hiwalk-mock: the simulated Hi as its own process, answering on SocketCAN (vcan) or a UDP bus in real time."""

from __future__ import annotations

import argparse
import gc
import logging
import math
import signal
import sys
import threading
from typing import TYPE_CHECKING

from hiwalk.cli_args import (
    OneLineParser,
    add_verbosity,
    checked,
    has_extra,
    load_command_robot,
    parse_command_line,
    positive_seconds,
)
from hiwalk.deploy.realtime import RealtimeRequest, acquire, release
from hiwalk.hal.interfaces import INTERFACES
from hiwalk.mock.poses import INITIAL_POSES
from hiwalk.shipped import DEFAULT_ROBOT_DIR
from hiwalk.terrain.option import SPEC_HELP, terrain_option

if TYPE_CHECKING:
    from hiwalk.robot import Robot

log = logging.getLogger("hiwalk.mock.cli")  # by name: the module also runs as __main__
MIN_PHYSICS_DT_S = 1e-4  # finer steps only slow the simulation down


def parser() -> OneLineParser:
    """hiwalk-mock's arguments."""
    p = OneLineParser(prog="hiwalk-mock", description=__doc__.split(":", 1)[1].strip())
    p.add_argument("--robot", default=str(DEFAULT_ROBOT_DIR), help="robot description directory")
    p.add_argument("--can", required=True, metavar="CHANNELS",
                   help="one channel per robot.yaml port, in order (vcan0,vcan1,vcan2,vcan3), as port=channel "
                        "pairs, or one numbered name for consecutive ones (vcan0; udp_multicast: a UDP port, 43113)")
    p.add_argument("--interface", default="socketcan", choices=INTERFACES,
                   help="python-can interface: socketcan, or udp_multicast where this host has no SocketCAN "
                        "(virtual only reaches buses inside this process)")
    p.add_argument("--physics-dt", type=positive_seconds, default=0.001,
                   help=f"physics step in seconds ({MIN_PHYSICS_DT_S:g} to robot.yaml's control.physics_timestep)")
    p.add_argument("--initial", default="standing", choices=INITIAL_POSES)
    p.add_argument("--imu-rate", type=checked(float, lambda v: math.isfinite(v) and v > 0, "a rate in Hz > 0"),
                   default=500.0, help="IMU frames per second (at most one per physics step)")
    p.add_argument("--terrain", type=terrain_option, metavar="SPEC", help=f"the ground: {SPEC_HELP} (default flat)")
    p.add_argument("--actuators", metavar="FILE",
                   help="the motors' model (YAML: armature, damping, frictionloss, gain scales, delay, torque-speed "
                        "envelope per motor model or joint; hiwalk-sysid's identified.yaml; default robot.yaml's)")
    p.add_argument("--seconds", type=positive_seconds, default=None, help="stop after this long (default: Ctrl-C)")
    p.add_argument("--realtime-priority", type=int, choices=range(99), metavar="0..98",
                   help="SCHED_FIFO priority of the simulation, with its memory locked (default robot.yaml "
                        "control.realtime_priority; 0: the default scheduler): a mock behind the wall clock "
                        "starves the deploy beside it")
    return add_verbosity(p)


def check_timing(p: OneLineParser, args: argparse.Namespace, robot: Robot) -> None:
    """The physics step and IMU rate the robot description allows; refused before anything opens."""
    if not MIN_PHYSICS_DT_S <= args.physics_dt <= robot.physics_timestep:
        p.error(f"argument --physics-dt: expected seconds in [{MIN_PHYSICS_DT_S:g}, {robot.physics_timestep:g}] "
                f"(robot.yaml control.physics_timestep), got {args.physics_dt:g}")
    if args.imu_rate * args.physics_dt > 1.0 + 1e-9:
        p.error(f"argument --imu-rate: expected at most one frame per physics step ({1.0 / args.physics_dt:g} Hz "
                f"at --physics-dt {args.physics_dt:g}), got {args.imu_rate:g}")


def main(argv: list[str] | None = None) -> int:
    """hiwalk-mock: the simulated Hi answering the motors' protocol on a CAN bus until stopped."""
    p = parser()
    args = parse_command_line(p, argv)
    if not has_extra(p, "mock"):
        return 2
    # the robot description, python-can and MuJoCo load here, after the arguments
    from hiwalk.hal.bus import expand_channels, socketcan_missing
    from hiwalk.hal.errors import HalError
    from hiwalk.mock.robot import MockRobot

    robot = load_command_robot(p, args.robot)
    if robot is None:
        return 2
    check_timing(p, args, robot)
    from hiwalk.mock.actuators import ActuatorFileError, ActuatorModel

    try:
        actuators = ActuatorModel.from_file(args.actuators, robot) if args.actuators else None
    except ActuatorFileError as error:
        log.error(f"hiwalk-mock: --actuators {error}")
        return 2

    try:
        if args.interface == "socketcan":
            missing = socketcan_missing(f"--can {args.can}")
            if missing:
                raise HalError(missing)
        mock = MockRobot(robot, interface=args.interface, channels=expand_channels(robot, args.can),
                         physics_dt=args.physics_dt, initial=args.initial, imu_rate_hz=args.imu_rate,
                         terrain=args.terrain, actuators=actuators)
        mock.open()
    except (HalError, ValueError) as error:
        log.error(f"hiwalk-mock: {error}")
        return 2

    stop = threading.Event()
    previous = {signum: signal.signal(signum, lambda *_: stop.set())
                for signum in (signal.SIGINT, signal.SIGTERM)}
    timer = threading.Timer(args.seconds, stop.set) if args.seconds is not None else None
    if timer is not None:
        timer.start()
    # Before the host speaks: locking the memory of a loaded MuJoCo takes longer than a probe waits.
    priority = robot.realtime_priority if args.realtime_priority is None else args.realtime_priority
    grant = acquire(RealtimeRequest(priority=priority))
    log.info(f"hiwalk-mock: {grant.line()}")
    wiring = ", ".join(f"{port}={channel}" for port, channel in mock.channels.items())
    log.info(f"hiwalk-mock: {robot.name} ({args.initial}) answering on {args.interface} {wiring}; Ctrl-C stops")
    log.info(f"hiwalk-mock: motors: {mock.actuators.describe(robot)}")
    # A collection of the oldest generation walks every tracked object: 40-55 ms for the mock's 66,000, longer
    # than the deploy's 30 ms IMU age limit. Collect now and keep the collector off them, as the deploy does.
    gc.collect()
    gc.freeze()
    try:
        # A robot standing with its motors off falls within a second: it is held until a host speaks.
        if mock.wait_for_host(stop):
            log.info(f"hiwalk-mock: a host spoke; simulating from {mock.sim_time:.2f} s")
            mock.run_realtime(stop)
    finally:
        release(grant)
        mock.close()
        if timer is not None:
            timer.cancel()
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    log.info(f"hiwalk-mock: stopped at {mock.sim_time:.2f} s simulated; {mock.stats}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
