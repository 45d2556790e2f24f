"""The deploy loop's timing in real time with the MuJoCo mock, over N seconds of walking.

    .venv/bin/python benchmarks/deploy_loop.py [--seconds 60] [--policy policies/hi_lstm.onnx] [--one-to-many]
        [--mock-process] [--no-warm] [--gamepad [--pad-rate 250]] [--realtime-priority 0..98] [--cpu N]

The session is `hiwalk-deploy --mock` (real time): one cycle per 20 ms; the mock simulates each period in the
loop's thread before the clock sleeps to the period's start, so its physics is measured apart from the loop.
With --mock-process it is the deploy as on the robot instead, alone in its process, its bus waiting on sockets:
`hiwalk-mock` runs in a process of its own and both talk over python-can's UDP bus (docs/hal.md).
Figures over the walking cycles:

    own work    from the replies being in to the command being ready, plus recording its row (safety checks,
                state machine, observation, inference, filter, telemetry row): everything but the bus
    response    from the replies being in to the command being on the bus: the controller's part of the
                latency from a motor's state to the command that answers it (own work before the send, and
                the send)
    inference   the policy's onnxruntime call alone
    warm-up     the policy run on scratch buffers before the replies are read (LoopConfig.warm_policy; on the
                robot the replies are on the wire meanwhile; --no-warm: the loop without it)
    request     MotorBus.request_state (every motor's state request); bus send: MotorBus.send (encoding and
                writing every motor's command frame); bus receive: MotorBus.receive (waiting, decoding)
    flush       telemetry written after the command is out (CAN log lines, a cycle chunk every second)
    mock        the simulator's share of each period (physics, firmware, answering frames)
    jitter      how late each period started against its schedule; deadline misses: periods that started
                late because the previous one ran over (a mock slower than real time pushes the schedule
                back instead: the figure says by how much)

With --gamepad the command comes from the pad (`--command gamepad`): the evdev reader's thread over a stand-in
device whose events a separate process paces (--pad-rate events a second, the sticks moving, the deadman held;
the kernel's side costs the interpreter nothing), the live status line's thread when stderr is a terminal, and
per cycle what reading the pad adds to the loop's own work: draining the reader's queue, the gamepad logic,
queueing the events for the recorder's thread, and the command; in wall time, and in the loop thread's CPU time,
which leaves out the preemption a shared machine adds to every figure (the threads' share of the interpreter
shows in wall time only).

Then the same policy alone, to tell the code's cost from the machine's: its call back to back (caches hot),
once per period after the clock's wait (sleep, then spin to the period's start), and the same after a warm-up
call. On a virtual machine whose caches other tenants share the second is several times the first: what the
loop's figures cost on a dedicated core lies nearer the hot one.

Without --policy (and no policies/hi_lstm.onnx) an untrained LSTM policy is exported first: its timing is that
of the trained one (same network); it may fall, which ends the run early (the tilt trips), so give it a
generous --max-tilt if it does.
"""

from __future__ import annotations

import argparse
import math
import os
import random
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np

from hiwalk.deploy.clock import RealTimeClock
from hiwalk.deploy.cycle_record import STATES
from hiwalk.deploy.cycle_times import CycleTimes
from hiwalk.deploy.loop import LoopConfig
from hiwalk.deploy.safety import SafetyConfig
from hiwalk.deploy.session import Session, SessionOptions
from hiwalk.deploy.state_machine import State
from hiwalk.deploy.telemetry import read_cycles, read_events
from hiwalk.policy import OnnxPolicy
from hiwalk.robot import load_robot
from hiwalk.shipped import DEFAULT_POLICY


def untrained_policy(folder: Path) -> Path:
    from hiwalk.train.export import export_untrained_lstm

    return export_untrained_lstm(load_robot(), folder / "untrained_lstm.onnx")


def inference_alone(policy_path: Path, period_s: float, calls: int = 300) -> dict[str, np.ndarray]:
    """The policy's call (ms) back to back, once per period after RealTimeClock's wait, and the same after a
    warm-up call."""
    policy = OnnxPolicy(policy_path)
    observation = np.zeros(policy.metadata.obs_dim, np.float32)

    def timed(wait: Callable[[], object], warm: bool = False) -> np.ndarray:
        times = []
        for _ in range(calls):
            wait()
            if warm:
                policy.warm()
            started = time.perf_counter()
            policy(observation)
            times.append(time.perf_counter() - started)
        return np.asarray(times[10:]) * 1e3  # the first calls allocate

    clock = RealTimeClock(period_s)
    clock.start()
    return {"back to back": timed(lambda: None), "after a period": timed(clock.wait_next_tick),
            "warmed first": timed(clock.wait_next_tick, warm=True)}


def start_mock_process(first_port: str) -> subprocess.Popen:
    """hiwalk-mock on the UDP bus in a process of its own, once it answers."""
    process = subprocess.Popen([sys.executable, "-m", "hiwalk.mock.cli", "--interface", "udp_multicast",
                                "--can", first_port], stdout=subprocess.PIPE, text=True)
    assert process.stdout is not None
    line = process.stdout.readline()
    if "answering on" not in line:
        process.kill()
        raise SystemExit(f"hiwalk-mock did not start: {line.strip() or 'no output'}")
    return process


PACER = """import os, sys, time
period = 1.0 / float(sys.argv[1])
next_at = time.monotonic()
while True:
    next_at += period
    time.sleep(max(0.0, next_at - time.monotonic()))
    os.write(1, b"x")
"""


class PacedPad:
    """A stand-in for evdev.InputDevice: a pad whose left stick moves (one ABS_Y event per byte a pacing
    process writes), the deadman (LB) held; what the evdev reader uses of a device."""

    def __init__(self, path: str, rate_hz: float = 250.0) -> None:
        from evdev import ecodes

        self.name, self.path, self._ecodes = "paced stand-in pad", path, ecodes
        self._pacer = subprocess.Popen([sys.executable, "-c", PACER, str(rate_hz)], stdout=subprocess.PIPE)
        self.fd = self._pacer.stdout.fileno()
        self._count = 0

    def capabilities(self) -> dict:
        from hiwalk.deploy.gamepad import load_mapping

        codes = [self._ecodes.ecodes[c] for c in load_mapping().codes()]
        return {self._ecodes.EV_KEY: [c for c in codes if c >= 0x100],
                self._ecodes.EV_ABS: [(c, None) for c in codes if c < 0x100]}

    def absinfo(self, code: int):
        from collections import namedtuple

        info = namedtuple("AbsInfo", "value min max")
        return info(0, 0, 255) if code in (self._ecodes.ABS_Z, self._ecodes.ABS_RZ) else info(0, -32768, 32767)

    def active_keys(self) -> list[int]:
        return [self._ecodes.BTN_TL]

    def read(self):
        from evdev import InputEvent

        events = []
        for _ in os.read(self.fd, 4096):
            self._count += 1
            value = -14000 + int(2000 * math.sin(self._count / 25.0))  # vx about 0.27 m/s, swaying
            events.append(InputEvent(0, 0, self._ecodes.EV_ABS, self._ecodes.ABS_Y, value))
        return iter(events)

    def close(self) -> None:
        self._pacer.kill()
        self._pacer.wait()


def attach_gamepad(session: Session, rate_hz: float) -> tuple[list[float], list[float]]:
    """The session's command source swapped for the pad (before connecting); per cycle, what reading it adds to
    the loop's work (s), wall time and the loop thread's CPU time (which a busy machine's preemption leaves out),
    filled as the session runs."""
    from hiwalk.deploy.gamepad import load_mapping
    from hiwalk.deploy.gamepad_reader import EvdevFeed, GamepadCommand

    mapping = load_mapping()
    feed = EvdevFeed("stand-in", mapping, open_device=lambda path: PacedPad(path, rate_hz))
    pad = GamepadCommand(feed, mapping.with_ranges(feed.ranges), "paced stand-in")
    session.commands.close()
    session.commands = session.loop.commands = pad
    pad.attach(session.loop)
    times: list[float] = []
    cpu: list[float] = []
    requests, command = pad.operator_requests, pad.command

    def timed_requests(machine, now):
        started, started_cpu = time.perf_counter(), time.thread_time()
        result = requests(machine, now)
        times.append(time.perf_counter() - started)
        cpu.append(time.thread_time() - started_cpu)
        return result

    def timed_command(walk_time_s):
        started, started_cpu = time.perf_counter(), time.thread_time()
        result = command(walk_time_s)
        times[-1] += time.perf_counter() - started  # the same cycle's
        cpu[-1] += time.thread_time() - started_cpu
        return result

    pad.operator_requests, pad.command = timed_requests, timed_command  # type: ignore[method-assign]
    return times, cpu


def row(name: str, values_ms: np.ndarray) -> str:
    if values_ms.size == 0:
        return f"{name:<14}{'-':>10}"
    p50, p99, worst = np.percentile(values_ms, 50), np.percentile(values_ms, 99), values_ms.max()
    return f"{name:<14}{p50:>10.3f}{p99:>10.3f}{worst:>10.3f}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="seconds of walking to measure")
    parser.add_argument("--policy", type=Path, default=None)
    parser.add_argument("--command", default="0.3,0,0")
    parser.add_argument("--one-to-many", action="store_true")
    parser.add_argument("--mock-process", action="store_true",
                        help="hiwalk-mock in its own process over python-can's UDP bus: the loop as on the robot")
    parser.add_argument("--no-warm", action="store_true", help="the loop without its warm-up of the policy")
    parser.add_argument("--max-tilt", type=float, default=SafetyConfig.max_tilt_rad)
    parser.add_argument("--gamepad", action="store_true", help="the command from a (stand-in) pad, timed")
    parser.add_argument("--pad-rate", type=float, default=250.0, help="with --gamepad: the pad's events a second")
    parser.add_argument("--realtime-priority", type=int, default=None,
                        help="SCHED_FIFO priority (default robot.yaml's; 0: the default scheduler)")
    parser.add_argument("--cpu", type=int, default=None, help="pin the loop to this core")
    args = parser.parse_args(argv)

    with tempfile.TemporaryDirectory() as scratch:
        policy = args.policy or (DEFAULT_POLICY if DEFAULT_POLICY.is_file()
                                 else untrained_policy(Path(scratch)))
        stand_s, ramp_s = 0.5, 2.0
        mock_process = None
        if args.mock_process:
            first_port = str(random.randrange(20000, 60000, len(load_robot().can.ports)))
            mock_process = start_mock_process(first_port)
            wiring = {"mock": False, "interface": "udp_multicast", "can": first_port}
        else:
            wiring = {"mock": True, "can": ",".join(f"bench-{p}" for p in load_robot().can.ports)}
        options = SessionOptions(
            policy=policy, command=args.command, one_to_many=args.one_to_many, **wiring, stand_time=stand_s,
            runs=Path(scratch) / "runs", safety=replace(SafetyConfig(), max_tilt_rad=args.max_tilt),
            loop=LoopConfig(ramp_min_s=ramp_s, duration_s=0.02 + ramp_s + stand_s + args.seconds,
                            warm_policy=not args.no_warm),
            realtime_priority=args.realtime_priority, cpu=args.cpu,
        )
        session = Session(options)
        mock_time: list[float] = []
        pad_times: tuple[list[float], list[float]] | None = None
        try:
            session.open()
            session.loop.times = CycleTimes(keep_samples=True)  # cycle by cycle, to pick the walking ones
            pad_times = attach_gamepad(session, args.pad_rate) if args.gamepad else None
            if session.mock is not None:
                advance = session.mock.advance

                def timed_advance(seconds: float) -> None:
                    started = time.perf_counter()
                    advance(seconds)
                    mock_time.append(time.perf_counter() - started)

                session.mock.advance = timed_advance  # type: ignore[method-assign]
            session.connect()
            mock_time.clear()
            started = time.monotonic()
            ending = session.run()
            wall = time.monotonic() - started
            behind_s = session.timing().get("mock_behind_s", 0.0)  # the in-process mock's only
            realtime = session.realtime.line() if session.realtime is not None else "real time: not asked"
        finally:
            session.close("finished", None)
            if mock_process is not None:
                mock_process.terminate()
                mock_process.wait()
        loop = session.loop
        cycles = read_cycles(session.folder)
        pad_recorded = sum(len(e["events"]) for e in read_events(session.folder) if e["kind"] == "pad")
        alone = inference_alone(policy, 1.0 / load_robot().policy_rate_hz)

    walking = cycles["state"] == STATES.index(State.WALK)
    times = loop.times
    ms = {name: np.asarray(getattr(times, name).samples)[walking] * 1e3
          for name in ("work", "response", "request", "send", "receive", "flush", "lateness")}
    # Per cycle: the rest of the previous period (none before the first), then one step before the replies.
    pairs = np.asarray([0.0, *mock_time])
    per_cycle = pairs[: 2 * (len(pairs) // 2)].reshape(-1, 2).sum(axis=1)[: len(walking)] * 1e3
    mock_ms = per_cycle[walking[: len(per_cycle)]]
    inference = np.asarray(times.inference.samples) * 1e3
    misses = int(cycles["missed"][walking].sum())
    walked_s = walking.sum() / load_robot().policy_rate_hz
    cause = next((t.cause for t in reversed(loop.machine.history) if t.target is State.DAMP), "")
    where = "hiwalk-mock in its own process (udp_multicast)" if args.mock_process else "the in-process mock"
    print(f"deploy loop, real time with {where}: {walking.sum()} walking cycles "
          f"({walked_s:.1f} s) of {len(walking)}, session {wall:.1f} s wall, ended: {ending} ({cause})")
    print(f"policy {policy.name}, bus {'one-to-many' if args.one_to_many else 'one frame per motor'}, "
          f"warm-up {'off' if args.no_warm else 'on'}; {realtime}")
    print(f"{'ms':<14}{'p50':>10}{'p99':>10}{'max':>10}")
    print(row("own work", ms["work"]))
    print(row("response", ms["response"]))
    print(row("inference", inference))
    print(row("warm-up", np.asarray(times.warm.samples) * 1e3))
    print(row("request", ms["request"]))
    print(row("bus send", ms["send"]))
    print(row("bus receive", ms["receive"]))
    print(row("flush", ms["flush"]))
    print(row("mock", mock_ms))
    print(row("jitter", ms["lateness"]))
    behind = "" if args.mock_process else (f"; the mock fell {behind_s:.2f} s behind the wall clock (simulating "
                                           "slower than real time)")
    print(f"deadline misses while walking: {misses}{behind}")
    if pad_times is not None:
        print(f"gamepad at {args.pad_rate:g} events/s ({pad_recorded} recorded in events.jsonl): what reading the pad "
              f"adds to own work")
        for name, values in zip(("  pad (wall)", "  pad (CPU)"), pad_times, strict=True):
            print(row(name, np.asarray(values[: len(walking)])[walking[: len(values)]] * 1e3))
    print("the policy alone (the machine, not the loop):")
    for name, values in alone.items():
        print(row(f"  {name}", values))
    return 0


if __name__ == "__main__":
    sys.exit(main())
