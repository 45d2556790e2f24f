"""The fault campaign: the shipped policy walks the main job's command sequence on the mock through the whole
deploy stack while the wire, the motors, the IMU, the policy or the loop misbehave; one table row per fault.

    python benchmarks/fault_campaign.py --quick                 # every fault once, lockstep, 8 s of walking
    python benchmarks/fault_campaign.py --only loss --sessions 10 --seconds 60    # the loss floors, real time
    python benchmarks/fault_campaign.py --soak 30               # 30 min walking at 1 % loss both ways
    python benchmarks/fault_campaign.py --world --sessions 10   # the operator's world (operator_world.py)

A session is the README's main job (`hiwalk-deploy --mock --command policies/demo_commands.yaml`) driven from
here: the fault starts once the motors are connected (loss, delay: the whole session) or 2 s into walking (the
rest; halfway through shorter walks), and the session ends by --seconds of walking or by DAMP. Columns:
sessions; trips and their causes; DAMP before a motor's own command timeout fired (every tripped session); time
from the fault to DAMP (median / max); falls before DAMP (pelvis under FALL_HEIGHT_M); replies lost and late
per session (median); the run folder read back whole (meta.json, events.jsonl, the cycle rows). Real time by
default; `--lockstep` runs simulated time as fast as the CPU allows (the timing faults then measure the loop's
logic, not the machine).
"""

from __future__ import annotations

import argparse
import itertools
import math
import os
import resource
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hiwalk.deploy.commands import CommandSource, command_source
from hiwalk.deploy.loop import LoopConfig
from hiwalk.deploy.session import Session, SessionOptions
from hiwalk.deploy.state_machine import EndReason, Event, State
from hiwalk.deploy.telemetry import read_cycles, read_events, read_meta
from hiwalk.hal.protocol import Fault
from hiwalk.policy import OnnxPolicy
from hiwalk.shipped import DEFAULT_POLICY

DEMO_COMMANDS = Path(__file__).resolve().parents[1] / "policies" / "demo_commands.yaml"
DEMO_LENGTH_S = 60.0  # the script's rows span its first minute; the soak repeats it
FALL_HEIGHT_M = 0.30  # pelvis height under which the robot is down (it walks at about 0.42)
LATE_ONSET_S = 2.0  # faults other than loss and delay start this far into walking
_sessions = itertools.count()


class FaultyPolicy:
    """The policy, whose outputs turn bad once `active`: nan, inf, huge or oscillating."""

    def __init__(self, policy: OnnxPolicy, kind: str) -> None:
        self.policy, self.kind, self.active, self._calls = policy, kind, False, 0

    def __getattr__(self, name: str):
        return getattr(self.policy, name)

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        action = self.policy(observation)
        if not self.active:
            return action
        self._calls += 1
        values = {"nan": math.nan, "inf": math.inf, "huge": 1e6,
                  "oscillating": 1e3 * (-1.0) ** self._calls}[self.kind]
        return np.full_like(action, values)


@dataclass(frozen=True)
class Scenario:
    name: str
    start: Callable[[Session], None]  # inject the fault
    at_connect: bool = False  # from the start of the session (else LATE_ONSET_S into walking)
    stop: Callable[[Session], None] | None = None  # end the fault this long after it started
    lasts_s: float = math.inf


def _set(**knobs) -> Callable[[Session], None]:
    def start(session: Session) -> None:
        for name, value in knobs.items():
            setattr(session.mock.faults, name, value)
    return start


def _silent_port(port: str) -> Callable[[Session], None]:
    def start(session: Session) -> None:
        session.mock.faults.silent_motors = tuple(j.name for j in session.robot.joints if j.motor.port == port)
    return start


def _policy_output(kind: str) -> Callable[[Session], None]:
    def start(session: Session) -> None:
        session.loop.driver.policy.active = True
    start.kind = kind  # type: ignore[attr-defined]
    return start


def _stall(seconds: float) -> Callable[[Session], None]:
    def start(session: Session) -> None:
        # The loop is held up; the motors run on (the mock simulates them) holding their last target.
        if not session.options.lockstep:
            time.sleep(seconds)
        session.mock.advance(seconds)
    return start


def scenarios() -> list[Scenario]:
    loss = [Scenario(f"loss {label} {rate:.0%}", _set(**{knob: rate for knob in knobs}), at_connect=True)
            for label, knobs in (("replies", ("drop_rate",)), ("commands", ("command_drop_rate",)),
                                 ("both ways", ("drop_rate", "command_drop_rate")))
            for rate in (0.01, 0.05, 0.20)]
    delay = [Scenario(f"reply delay {ms} ms", _set(reply_delay_s=ms / 1000), at_connect=True) for ms in (5, 15, 25)]
    return [
        *loss, *delay,
        Scenario("replay 50 ms", _set(replay_after_s=0.05), at_connect=True),
        Scenario("silent motor (l_knee)", _set(silent_motors=("l_knee",))),
        Scenario("silent port (can2)", _silent_port("can2")),
        Scenario("fault code (l_knee over temp)", _set(fault_codes={"l_knee": int(Fault.MOTOR_OVER_TEMPERATURE)})),
        Scenario("heat ramp 20 C/s", _set(temperature_ramp_c_per_s=20.0)),
        Scenario("IMU dropout", _set(imu_dropout=True)),
        Scenario("IMU frozen", _set(imu_frozen=True)),
        Scenario("one glitched reading (-10 rad)", _set(glitch={"l_knee": (-10.0, 0.0)}), stop=_set(glitch={}),
                 lasts_s=0.02),  # the replies of one cycle
        Scenario("glitched readings (-10 rad, held)", _set(glitch={"l_knee": (-10.0, 0.0)})),
        *(Scenario(f"policy output {kind}", _policy_output(kind)) for kind in ("nan", "inf", "huge", "oscillating")),
        Scenario("loop stall 30 ms", _stall(0.03)),
        Scenario("loop stall 70 ms", _stall(0.07)),
    ]


@dataclass
class Outcome:
    tripped: bool
    cause: str | None
    damp_before_timeout: bool
    to_damp_s: float
    fell_before_damp: bool
    lost: int
    late: int
    readable: bool
    rss_mb: list[float] = field(default_factory=list)
    folder_mb: float = 0.0


class RepeatingCommand(CommandSource):
    """A command script played again and again (the soak walks for longer than the script)."""

    def __init__(self, source: CommandSource, period_s: float) -> None:
        self.source, self.period_s = source, period_s

    def command(self, walk_time_s: float) -> np.ndarray:
        return self.source.command(walk_time_s % self.period_s)


def _rss_mb() -> float:
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def run_one(scenario: Scenario, walk_s: float, lockstep: bool, runs: Path, seed: int,
            sample_rss_s: float = 0.0) -> Outcome:
    channels = ",".join(f"campaign-{next(_sessions)}-{p}" for p in ("a", "b", "c", "d"))
    options = SessionOptions(policy=DEFAULT_POLICY, can=channels, mock=True, lockstep=lockstep,
                             command=str(DEMO_COMMANDS), runs=runs, seed=seed, stand_time=0.5,
                             loop=LoopConfig(duration_s=None))
    session = Session(options)
    kind = getattr(scenario.start, "kind", None)
    code, message = "error", None
    try:
        session.open()
        if walk_s > DEMO_LENGTH_S:
            session.loop.commands = RepeatingCommand(command_source(str(DEMO_COMMANDS)), DEMO_LENGTH_S)
        if kind is not None:
            session.loop.driver.policy = FaultyPolicy(session.loop.driver.policy, kind)
        session.connect()
        loop, mock = session.loop, session.mock
        onset: list[float] = []
        fell, timed_out_before_damp, rss = [False], [False], []
        if scenario.at_connect:
            scenario.start(session)
            onset.append(loop.clock.now())
        walk_started: list[float] = []
        stopped: list[float] = []
        next_rss = [0.0]

        def after_cycle() -> None:
            now = loop.clock.now()
            state = loop.machine.state
            if state is State.WALK and not walk_started:
                walk_started.append(now)
            if walk_started and not onset and now - walk_started[0] >= min(LATE_ONSET_S, walk_s / 2):
                scenario.start(session)
                onset.append(loop.clock.now())
            if scenario.stop is not None and onset and not stopped and now - onset[0] >= scenario.lasts_s - 1e-9:
                scenario.stop(session)
                stopped.append(now)
            if state is not State.DAMP:
                fell[0] |= float(mock.data.qpos[2]) < FALL_HEIGHT_M
                timed_out_before_damp[0] |= bool(mock.firmware.timed_out.any())
            if sample_rss_s and walk_started and now >= next_rss[0]:
                rss.append(_rss_mb())
                next_rss[0] = now + sample_rss_s
            if walk_started and now - walk_started[0] >= walk_s and state is State.WALK:
                loop.request(Event.DAMP, f"campaign: {walk_s:g} s of walking over")

        end = loop.run(after_cycle)
        code = {EndReason.FINISHED: "finished", EndReason.SAFETY: "safety"}.get(end, "error")
        damp = next(t for t in loop.machine.history if t.target is State.DAMP)
        message = damp.cause
        trip = next((e for e in read_events(session.folder) if e["kind"] == "trip"), None)
        start = onset[0] if onset else math.nan
        stats = session.bus.stats
        outcome = Outcome(end is EndReason.SAFETY, trip["cause"] if trip else None, not timed_out_before_damp[0],
                          damp.time - start, fell[0], stats.lost, stats.late, False, rss)
    finally:
        session.close(code, message)
    try:
        read_meta(session.folder)
        read_events(session.folder)
        read_cycles(session.folder)
        outcome.readable = True
    except Exception:  # any failure to read back is what this column reports
        outcome.readable = False
    outcome.folder_mb = sum(f.stat().st_size for f in session.folder.iterdir()) / 2**20
    return outcome


def _row(name: str, outcomes: list[Outcome]) -> str:
    trips = [o for o in outcomes if o.tripped]
    causes = ", ".join(f"{c} {sum(o.cause == c for o in trips)}" for c in sorted({o.cause or "?" for o in trips}))
    times = [o.to_damp_s * 1e3 for o in trips if math.isfinite(o.to_damp_s)]
    to_damp = f"{statistics.median(times):.0f} / {max(times):.0f}" if times else "-"
    before = f"{sum(o.damp_before_timeout for o in trips)}/{len(trips)}" if trips else "-"
    lost, late = (statistics.median(getattr(o, name) for o in outcomes) for name in ("lost", "late"))
    readable = sum(o.readable for o in outcomes)
    return (f"| {name} | {len(outcomes)} | {len(trips)}{f' ({causes})' if causes else ''} | {before} | {to_damp} "
            f"| {sum(o.fell_before_damp for o in outcomes)} | {lost:.0f} | {late:.0f} | {readable}/{len(outcomes)} |")


HEADER = ("| fault | sessions | trips (causes) | DAMP before motor timeout | fault to DAMP ms (median / max) "
          "| falls before DAMP | replies lost | replies late | run folder readable |\n"
          "|---|---|---|---|---|---|---|---|---|")


def soak(minutes: float, lockstep: bool, runs: Path) -> None:
    scenario = Scenario("soak: loss both ways 1%", _set(drop_rate=0.01, command_drop_rate=0.01), at_connect=True)
    started = time.monotonic()
    outcome = run_one(scenario, minutes * 60.0, lockstep, runs, seed=0, sample_rss_s=10.0)
    after_first_minute = outcome.rss_mb[min(6, len(outcome.rss_mb) - 1)]
    growth = (max(outcome.rss_mb[6:] or [after_first_minute]) - after_first_minute) / after_first_minute
    print(HEADER)
    print(_row(scenario.name, [outcome]))
    print(f"\nsoak {minutes:g} min of walking ({time.monotonic() - started:.0f} s wall): trips "
          f"{int(outcome.tripped)}, resident memory {after_first_minute:.0f} MB after the first minute, "
          f"{outcome.rss_mb[-1]:.0f} MB at the end, growth {growth:+.1%} (max over the rest); run folder "
          f"{outcome.folder_mb:.1f} MB, {outcome.folder_mb / minutes:.2f} MB per minute")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="lockstep, one 8 s session per fault")
    parser.add_argument("--sessions", type=int, default=None, help="sessions per fault (default 3; quick 1)")
    parser.add_argument("--seconds", type=float, default=None, help="seconds of walking (default 60; quick 8)")
    parser.add_argument("--lockstep", action="store_true", help="simulated time as fast as the CPU allows")
    parser.add_argument("--only", nargs="*", default=(), help="faults whose name contains one of these words")
    parser.add_argument("--soak", type=float, default=None, metavar="MIN", help="the soak: MIN minutes walking")
    parser.add_argument("--runs", type=Path, default=None, help="keep the run folders here (default: deleted)")
    parser.add_argument("--world", action="store_true",
                        help="the operator's world instead: signals, a full disk, a second controller, latched motors")
    args = parser.parse_args(argv)
    sessions = args.sessions if args.sessions is not None else (1 if args.quick else 3)
    walk_s = args.seconds if args.seconds is not None else (8.0 if args.quick else 60.0)
    lockstep = args.lockstep or args.quick
    for name, value in (("--sessions", sessions), ("--seconds", walk_s), ("--soak", args.soak)):
        if value is not None and not (math.isfinite(value) and value > 0):
            parser.error(f"{name} {value}: expected a positive number")
    with tempfile.TemporaryDirectory() as scratch:
        runs = args.runs or Path(scratch)
        if args.soak is not None:
            soak(args.soak, lockstep, runs)
            return 0
        if args.world:
            sys.path.insert(0, str(Path(__file__).resolve().parent))
            from operator_world import world  # beside this script

            return world(sessions, lockstep, runs, args.only)
        chosen = [s for s in scenarios() if not args.only or any(word in s.name for word in args.only)]
        if not chosen:
            parser.error(f"--only {' '.join(args.only)}: no fault matches")
        print(f"{'lockstep' if lockstep else 'real time'}, {sessions} session(s) of {walk_s:g} s walking per "
              f"fault, pid {os.getpid()}", file=sys.stderr)
        print(HEADER, flush=True)
        for scenario in chosen:
            started = time.monotonic()
            outcomes = [run_one(scenario, walk_s, lockstep, runs, seed) for seed in range(sessions)]
            print(_row(scenario.name, outcomes), flush=True)
            print(f"  {scenario.name}: {time.monotonic() - started:.0f} s wall", file=sys.stderr, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
