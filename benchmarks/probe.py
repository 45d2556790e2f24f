"""The start-up probe on the lockstep mock: how long MotorBus.probe takes to identify all 23 motors, in simulated
time (what a real bus would wait) and in wall time (Python cost here), for each identification layout
HighTorque's sources show, and with one motor that reports nothing (the probe then waits out its timeout).

    .venv/bin/python benchmarks/probe.py [--timeout 0.1] [--repeats 5]

Simulated time is exact (lockstep: the mock answers within one physics step); wall time is the median over
the repeats and depends on the machine's load.
"""

from __future__ import annotations

import argparse
import statistics
import time

from hiwalk.hal.bus import MotorBus
from hiwalk.hal.protocol import Version, VersionLayout
from hiwalk.mock import MockRobot
from hiwalk.mock.firmware import FirmwareIdentity
from hiwalk.robot import Robot, load_robot


def layouts(robot: Robot) -> dict[str, dict[str, FirmwareIdentity]]:
    oldest = Version(0, 3, 3)
    return {
        "04 patch minor major, ASCII model": {},
        "packed .. B5 02 .., nibble model": {
            j.name: FirmwareIdentity(oldest, j.motor.model.name, version_layout=VersionLayout.PACKED,
                                     model_nibbles=True) for j in robot.joints},
        "one motor reports nothing": {robot.joints[3].name: FirmwareIdentity(None, None, hardware=None)},
    }


def probe_once(
    robot: Robot, identities: dict[str, FirmwareIdentity], timeout_s: float, run: int
) -> tuple[float, float]:
    """(simulated, wall) seconds of one probe on a fresh mock."""
    channels = {port: f"probe-benchmark-{run}-{port}" for port in robot.can.ports}
    mock = MockRobot(robot, channels=channels, initial="hanging", identities=identities)
    bus = MotorBus(robot, interface="virtual", channels=channels, clock=lambda: mock.sim_time,
                   wait=lambda _: mock.advance(mock.physics_dt))
    with mock, bus:
        simulated, wall = mock.sim_time, time.perf_counter()
        bus.probe(timeout_s=timeout_s, accept_unidentified=True)
        return mock.sim_time - simulated, time.perf_counter() - wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--timeout", type=float, default=0.1, help="the probe's timeout in seconds")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    robot = load_robot()
    run = 0
    print(f"probe of {len(robot.joints)} motors, timeout {1e3 * args.timeout:g} ms")
    for name, identities in layouts(robot).items():
        results = []
        for _ in range(args.repeats):
            results.append(probe_once(robot, identities, args.timeout, run))
            run += 1
        simulated = statistics.median(r[0] for r in results)
        wall = statistics.median(r[1] for r in results)
        print(f"  {name:36s} simulated {1e3 * simulated:6.1f} ms   wall {1e3 * wall:6.1f} ms (median)")


if __name__ == "__main__":
    main()
