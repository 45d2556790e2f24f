"""hiwalk-mock: the simulated Hi as its own process, answering on SocketCAN (vcan) or a UDP bus in real time."""

from __future__ import annotations

import argparse
import signal
import sys
import threading

from hiwalk.extras import missing_extra
from hiwalk.hal.bus import INTERFACES, expand_channels, socketcan_missing
from hiwalk.hal.errors import HalError
from hiwalk.mock.poses import INITIAL_POSES
from hiwalk.robot import DEFAULT_ROBOT_DIR, RobotConfigError, load_robot


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="hiwalk-mock", description=__doc__.split(":", 1)[1].strip())
    parser.add_argument("--robot", default=str(DEFAULT_ROBOT_DIR), help="robot description directory")
    parser.add_argument("--can", required=True, metavar="CHANNELS",
                        help="one channel per robot.yaml port, in order (vcan0,vcan1,vcan2,vcan3), as "
                             "port=channel pairs, or one numbered name for consecutive ones (vcan0; "
                             "udp_multicast: a UDP port, 43113)")
    parser.add_argument("--interface", default="socketcan", choices=INTERFACES,
                        help="python-can interface: socketcan, or udp_multicast where this host has no "
                             "SocketCAN (virtual only reaches buses inside this process)")
    parser.add_argument("--physics-dt", type=float, default=0.001, help="physics step in seconds")
    parser.add_argument("--initial", default="standing", choices=INITIAL_POSES)
    parser.add_argument("--imu-rate", type=float, default=500.0, help="IMU frames per second")
    parser.add_argument("--seconds", type=float, default=None, help="stop after this long (default: Ctrl-C)")
    args = parser.parse_args(argv)
    if missing := missing_extra("mock"):
        print(f"hiwalk-mock: {missing}", file=sys.stderr)
        return 2
    from hiwalk.mock.robot import MockRobot  # MuJoCo loads here, after the arguments

    try:
        if args.interface == "socketcan":
            missing = socketcan_missing(f"--can {args.can}")
            if missing:
                raise HalError(missing)
        robot = load_robot(args.robot)
        mock = MockRobot(robot, interface=args.interface, channels=expand_channels(robot, args.can),
                         physics_dt=args.physics_dt, initial=args.initial, imu_rate_hz=args.imu_rate)
        mock.open()
    except (HalError, RobotConfigError, ValueError) as error:
        print(f"hiwalk-mock: {error}", file=sys.stderr)
        return 2

    stop = threading.Event()
    previous = {signum: signal.signal(signum, lambda *_: stop.set())
                for signum in (signal.SIGINT, signal.SIGTERM)}
    timer = threading.Timer(args.seconds, stop.set) if args.seconds is not None else None
    if timer is not None:
        timer.start()
    wiring = ", ".join(f"{port}={channel}" for port, channel in mock.channels.items())
    print(f"hiwalk-mock: {robot.name} ({args.initial}) answering on {args.interface} {wiring}; Ctrl-C stops")
    try:
        # A robot standing with its motors off falls within a second: it is held until a host speaks.
        if mock.wait_for_host(stop):
            print(f"hiwalk-mock: a host spoke; simulating from {mock.sim_time:.2f} s")
            mock.run_realtime(stop)
    finally:
        mock.close()
        if timer is not None:
            timer.cancel()
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    print(f"hiwalk-mock: stopped at {mock.sim_time:.2f} s simulated; {mock.stats}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
