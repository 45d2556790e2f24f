"""One bus transaction for every motor of the robot: wall time on the virtual bus, frames and bytes it costs, and
the time the same frames need on a real CAN-FD bus (the physical floor), for the state request and for the MIT
command with and without one-to-many frames. The deploy loop runs two per cycle: a state request at the tick,
then the command as soon as it is ready.

    .venv/bin/python benchmarks/bus_cycle.py [--cycles 300]

The virtual-bus figures are Python cost on this machine: MotorBus.request_state or MotorBus.send, one lockstep
physics step of the mock (reading every frame, answering it, the firmware law, mj_step), and
MotorBus.receive(0). The physical floor
counts bits of each CAN-FD frame (29-bit id, bit-rate switch) at robot.yaml's arbitration and data rates,
without bit stuffing and with the worst case, per port; the ports run in parallel, so a cycle takes as long
as its busiest port. Motor processing time between command and reply is not included.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import can
import numpy as np

from hiwalk.hal.bus import JointCommand, MotorBus
from hiwalk.hal.imu_frames import IMU_FRAME_ID, IMU_FRAME_SIZE
from hiwalk.hal.protocol import FD_LENGTHS, Mode
from hiwalk.mock import MockRobot
from hiwalk.robot import Robot, load_robot

# Bits of a CAN-FD frame with an extended id (ISO 11898-1:2015).
ARBITRATION_BITS = 1 + 11 + 1 + 1 + 18 + 1 + 1 + 1 + 1  # SOF, id A, SRR, IDE, id B, RRS, FDF, res, BRS
CONTROL_BITS = 1 + 4  # ESI, DLC (data rate)
TRAILER_BITS = 1 + 1 + 1 + 7 + 3  # CRC delimiter, ACK, ACK delimiter, EOF, intermission (arbitration rate)


def crc_bits(payload: int) -> int:
    """Stuff count (4) + CRC (17 bits up to 16 bytes, else 21) + fixed stuff bits (first, then every 4)."""
    crc = 17 if payload <= 16 else 21
    return 4 + crc + math.ceil((4 + crc) / 4)


def frame_time_s(payload: int, bitrate: float, data_bitrate: float, worst_stuffing: bool) -> float:
    if payload not in FD_LENGTHS:
        raise ValueError(f"{payload} bytes is not a CAN-FD length")
    arbitration, data = ARBITRATION_BITS, CONTROL_BITS + 8 * payload
    if worst_stuffing:  # one stuff bit after every 4 bits once 5 equal bits opened the run
        arbitration += (arbitration - 1) // 4
        data += data // 4
    return (arbitration + TRAILER_BITS) / bitrate + (data + crc_bits(payload)) / data_bitrate


@dataclass
class Traffic:
    frames: dict[str, list[int]]  # port -> payload lengths in one cycle (both directions)
    frames_out: int
    frames_in: int
    bytes_out: int
    bytes_in: int


Transaction = Callable[[MotorBus], None]  # what the host sends: every motor then owes a reply


def capture(robot: Robot, name: str, transaction: Transaction, one_to_many: bool) -> Traffic:
    """The frames of one lockstep transaction, sniffed on every port."""
    channels = {port: f"bench-capture-{name}-{port}" for port in robot.can.ports}
    sniffers = {port: can.Bus(interface="virtual", channel=channel) for port, channel in channels.items()}
    mock = MockRobot(robot, channels=channels, initial="hanging")
    bus = MotorBus(robot, interface="virtual", channels=channels, one_to_many=one_to_many,
                   clock=lambda: mock.sim_time, stamp=lambda t: t)  # the mock stamps simulated time
    with mock, bus:
        transaction(bus)
        mock.advance(mock.physics_dt)
        bus.receive(0)
    frames, out, into, bytes_out, bytes_in = {}, 0, 0, 0, 0
    for port, sniffer in sniffers.items():
        frames[port] = []
        while (message := sniffer.recv(0)) is not None:
            if message.arbitration_id == IMU_FRAME_ID:  # counted apart: it is not part of the motor cycle
                continue
            frames[port].append(len(message.data))
            command = bool(message.arbitration_id & (1 << 15))
            out, into = out + command, into + (not command)
            bytes_out += len(message.data) * command
            bytes_in += len(message.data) * (not command)
        sniffer.shutdown()
    return Traffic(frames, out, into, bytes_out, bytes_in)


def _hold(robot: Robot) -> JointCommand:
    n = len(robot.joints)
    return JointCommand(Mode.MIT, robot.array("default_position"), np.zeros(n), np.zeros(n),
                        robot.array("kp"), robot.array("kd"))


def wall_times(robot: Robot, name: str, transaction: Transaction, one_to_many: bool, cycles: int
               ) -> dict[str, float]:
    """Median seconds of each part of a lockstep transaction on the virtual bus."""
    channels = {port: f"bench-wall-{name}-{port}" for port in robot.can.ports}
    mock = MockRobot(robot, channels=channels, initial="hanging")
    bus = MotorBus(robot, interface="virtual", channels=channels, one_to_many=one_to_many,
                   clock=lambda: mock.sim_time, stamp=lambda t: t)  # the mock stamps simulated time
    parts: dict[str, list[float]] = {"send": [], "mock step": [], "receive(0)": [], "bare step": []}
    with mock, bus:
        for _ in range(cycles):
            t0 = time.perf_counter()
            transaction(bus)
            t1 = time.perf_counter()
            mock.advance(mock.physics_dt)
            t2 = time.perf_counter()
            state = bus.receive(0)
            t3 = time.perf_counter()
            mock.advance(mock.physics_dt)  # a step with no frames waiting
            t4 = time.perf_counter()
            for name, seconds in zip(parts, (t1 - t0, t2 - t1, t3 - t2, t4 - t3), strict=True):
                parts[name].append(seconds)
    if not np.isfinite(state.position).all() or bus.stats.lost:
        raise RuntimeError(f"the benchmark cycle lost replies: {bus.stats}")
    return {name: float(np.median(values)) for name, values in parts.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--cycles", type=int, default=300)
    args = parser.parse_args()
    robot = load_robot()
    rate, data_rate = robot.can.bitrate, robot.can.data_bitrate
    print(f"{robot.name}: {len(robot.joints)} motors on {len(robot.can.ports)} ports, CAN-FD "
          f"{rate / 1e6:g} / {data_rate / 1e6:g} Mbit/s, one STATE_TEMP reply per motor to each transaction\n")
    header = (f"{'transaction':<16} {'out':>4} {'in':>4} {'bytes out':>9} {'bytes in':>8} | {'send':>7} "
              f"{'mock step':>9} {'receive':>7} {'total':>7} | {'floor nominal':>13} {'floor worst':>11}")
    print(header)
    print("-" * len(header))
    hold = _hold(robot)

    def send_hold(bus: MotorBus) -> None:
        bus.send(hold)

    transactions: dict[str, tuple[Transaction, bool]] = {
        "state request": (MotorBus.request_state, False),
        "MIT per motor": (send_hold, False),
        "MIT one-to-many": (send_hold, True),
    }
    floors: dict[str, list[float]] = {}
    for name, (transaction, one_to_many) in transactions.items():
        key = name.replace(" ", "-")
        traffic = capture(robot, key, transaction, one_to_many)
        wall = wall_times(robot, key, transaction, one_to_many, args.cycles)
        floors[name] = [max(sum(frame_time_s(size, rate, data_rate, worst) for size in sizes)
                            for sizes in traffic.frames.values()) for worst in (False, True)]
        total = wall["send"] + wall["mock step"] + wall["receive(0)"]
        print(f"{name:<16} {traffic.frames_out:>4} {traffic.frames_in:>4} {traffic.bytes_out:>9} "
              f"{traffic.bytes_in:>8} | {wall['send'] * 1e6:>5.0f}us "
              f"{wall['mock step'] * 1e6:>7.0f}us {wall['receive(0)'] * 1e6:>5.0f}us {total * 1e6:>5.0f}us | "
              f"{floors[name][0] * 1e6:>11.0f}us {floors[name][1] * 1e6:>9.0f}us")
    period_us = 1e6 / robot.policy_rate_hz
    for mit in ("MIT per motor", "MIT one-to-many"):
        low, high = (1e6 * (r + m) for r, m in zip(floors["state request"], floors[mit], strict=True))
        print(f"a deploy cycle, state request + {mit}: floor {low:.0f}-{high:.0f}us, "
              f"{100 * low / period_us:.0f}-{100 * high / period_us:.0f}% of the {period_us / 1e3:g} ms period")
    imu = [frame_time_s(IMU_FRAME_SIZE, rate, data_rate, worst) for worst in (False, True)]
    print(f"\nwall: medians over {args.cycles} cycles; 'mock step' includes one physics step "
          f"(a step with no frames waiting takes {wall['bare step'] * 1e6:.0f}us)")
    print(f"floor: the busiest port's frames back to back; the mock's IMU frame ({IMU_FRAME_SIZE} bytes) "
          f"adds {imu[0] * 1e6:.0f}-{imu[1] * 1e6:.0f}us per sample on its port")


if __name__ == "__main__":
    main()
