"""The operator's world, part of the fault campaign (`fault_campaign.py --world`): what the computer and the
people around it do to a session, through `hiwalk-deploy`'s own path (cli.run_session) on the mock.

    python benchmarks/fault_campaign.py --world --sessions 10            # real time, every case 10 times
    python benchmarks/fault_campaign.py --world --lockstep --only SIGHUP disk

Cases: each stop signal (SIGINT, SIGTERM, SIGHUP, SIGQUIT) in PASSIVE, RAMP, STAND and WALK; the run folder's
disk full from the walk's start, 1 s and 30 s into it (a real 64 MB tmpfs, filled to the last byte, where this
process may mount one; else file objects that raise ENOSPC); a controller already sending on the bus; one that
starts 1 s into walking; motors left latched by a command timeout, without and with --clear-timeouts. Columns:
sessions; the exit code as planned; rest then DAMP (PASSIVE: DAMP at once; a refusal: nothing moved); meta.json
complete (ended, exit, message, transitions); the case's own figure (cycles from a foreign frame to DAMP).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import statistics
import subprocess
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import can

from hiwalk.deploy.cli import run_session
from hiwalk.deploy.loop import DeployLoop, LoopConfig
from hiwalk.deploy.session import EXIT_CODES, Session, SessionOptions
from hiwalk.deploy.state_machine import State
from hiwalk.deploy.telemetry import read_meta
from hiwalk.hal.protocol import Mode, MotorCommand, encode_command, firmware_table
from hiwalk.robot import load_robot
from hiwalk.shipped import DEFAULT_POLICY

ROBOT = load_robot()
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT)
AFTER = {State.PASSIVE: ["damp"], State.RAMP: ["sit", "rest", "damp"], State.STAND: ["sit", "rest", "damp"],
         State.WALK: ["stop", "sit", "rest", "damp"]}
_count = iter(range(10**6))


@dataclass
class WorldOutcome:
    code: int
    expected: int
    rested: bool
    meta_complete: bool
    figure: float | None = None


@dataclass(frozen=True)
class WorldCase:
    name: str
    run: Callable[[Path, bool], WorldOutcome]


def _options(runs: Path, lockstep: bool, walk_s: float = 3.0, **changes: Any) -> SessionOptions:
    channels = ",".join(f"world-{next(_count)}-{p}" for p in ROBOT.can.ports)
    options = SessionOptions(policy=DEFAULT_POLICY, can=channels, mock=True, lockstep=lockstep, command="0.3,0,0",
                             runs=runs, stand_time=0.5, rest_time=0.5,
                             loop=LoopConfig(duration_s=0.02 + 2.0 + 0.5 + walk_s))
    return replace(options, **changes)


@contextlib.contextmanager
def _each_cycle(hook: Callable[[DeployLoop], None]) -> Iterator[None]:
    """`hook(loop)` before every cycle of the sessions run meanwhile."""
    step = DeployLoop.step

    def stepping(loop: DeployLoop) -> bool:
        hook(loop)
        return step(loop)

    DeployLoop.step = stepping  # type: ignore[method-assign]
    try:
        yield
    finally:
        DeployLoop.step = step  # type: ignore[method-assign]


def _run_meta(runs: Path) -> dict[str, Any]:
    return read_meta(next(p for p in sorted(runs.iterdir()) if (p / "meta.json").is_file()))


def _outcome(runs: Path, code: int, expected: int, after: State | None, figure: float | None = None
             ) -> WorldOutcome:
    meta = _run_meta(runs)
    targets = [t[1] for t in meta.get("transitions", [])]
    if after is None:  # refused: nothing moved
        rested = not targets or targets == ["passive"]
    else:
        rested = after.value in targets and targets[targets.index(after.value) + 1:] == AFTER[after]
    complete = all(meta.get(key) is not None for key in ("ended", "exit", "exit_code", "message"))
    return WorldOutcome(code, expected, rested, complete, figure)


def _signal_case(signum: int, state: State) -> WorldCase:
    def run(runs: Path, lockstep: bool) -> WorldOutcome:
        seen: list[int] = []

        def hook(loop: DeployLoop) -> None:
            if loop.machine.state is state:
                seen.append(loop.cycle_index)
                if len(seen) == (1 if state is State.PASSIVE else 3):
                    os.kill(os.getpid(), signum)

        with _each_cycle(hook):
            code = run_session(_options(runs, lockstep, passive_time=0.1 if state is State.PASSIVE else 0.02))
        return _outcome(runs, code, 128 + signum, state)

    return WorldCase(f"{signal.Signals(signum).name} in {state.value.upper()}", run)


def _fill(folder: Path) -> None:
    """Write filler until the file system says ENOSPC."""
    with (folder / "filler").open("wb", buffering=0) as filler:  # unbuffered: closing it writes nothing
        for size in (1 << 20, 1 << 12, 1):
            with contextlib.suppress(OSError):
                while True:
                    filler.write(b"\0" * size)


@contextlib.contextmanager
def _small_disk(runs: Path) -> Iterator[bool]:
    """A 64 MB tmpfs at `runs` when this process may mount one (root); False: none mounted."""
    runs.mkdir(parents=True, exist_ok=True)
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64m", "tmpfs", str(runs)],
                             capture_output=True).returncode == 0
    try:
        yield mounted
    finally:
        if mounted:
            subprocess.run(["umount", str(runs)], check=False)


def _disk_case(walked_s: float) -> WorldCase:
    def run(runs: Path, lockstep: bool) -> WorldOutcome:
        disk = runs / "disk"
        with _small_disk(disk) as mounted:
            if not mounted:
                raise RuntimeError("cannot mount a tmpfs here (needs root): the tests inject ENOSPC instead")
            filled: list[bool] = []

            def hook(loop: DeployLoop) -> None:
                machine = loop.machine
                if not filled and machine.state is State.WALK and machine.time_in_state(loop.clock.now()) \
                        >= walked_s:
                    _fill(disk)
                    filled.append(True)

            with _each_cycle(hook):
                code = run_session(_options(disk, lockstep, walk_s=walked_s + 1.0))
            folder = next(p for p in disk.iterdir() if (p / "meta.json").is_file())
            meta = read_meta(folder)
            outcome = _outcome(disk, code, 0, State.WALK)
            outcome.meta_complete &= meta.get("telemetry_failed", {}).get("errno") == "ENOSPC"
            shutil.move(str(folder), str(runs / folder.name))
        return outcome

    return WorldCase(f"disk full {walked_s:g} s into walking", run)


def _foreign_frame(motor_id: int) -> can.Message:
    arbitration_id, data = encode_command(motor_id, MotorCommand(Mode.MIT, kp=20.0, kd=1.0),
                                          table=firmware_table(ROBOT.can.firmware))
    return can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=True, is_fd=True,
                       bitrate_switch=True)


def _second_controller_case(mid_session: bool) -> WorldCase:
    def run(runs: Path, lockstep: bool) -> WorldOutcome:
        options = _options(runs, lockstep)
        port = ROBOT.can.ports[0]
        channel = options.can.split(",")[0]
        intruder = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
        frame = _foreign_frame(ROBOT.joints[0].motor.id)
        sent_at: list[int] = []
        damp_at: list[int] = []

        def hook(loop: DeployLoop) -> None:
            walking = loop.machine.state is State.WALK and loop.machine.time_in_state(loop.clock.now()) >= 1.0
            if (walking or not mid_session) and not damp_at:
                intruder.send(frame)  # one frame a cycle, as a controller would send
                sent_at.append(loop.cycle_index)
            if loop.machine.state is State.DAMP and not damp_at:
                damp_at.append(loop.cycle_index)

        stop = threading.Event()

        def controller() -> None:  # already there before the start: a frame every 10 ms, as the Hi's loop sends
            while not stop.wait(0.01):
                intruder.send(frame)

        sender = threading.Thread(target=controller, daemon=True)
        try:
            if not mid_session:
                sender.start()
                time.sleep(0.1)
                with _each_cycle(lambda loop: None):
                    code = run_session(options)
            else:
                with _each_cycle(hook):
                    code = run_session(options)
        finally:
            stop.set()
            if sender.is_alive():
                sender.join()
            intruder.shutdown()
        if not mid_session:
            meta = _run_meta(runs)
            named = port in (meta.get("message") or "") and channel in meta["message"]
            outcome = _outcome(runs, code, EXIT_CODES["hardware"], None)
            outcome.meta_complete &= named
            return outcome
        cycles = damp_at[0] - sent_at[0] if sent_at and damp_at else None
        outcome = _outcome(runs, code, EXIT_CODES["safety"], None)
        meta = _run_meta(runs)
        outcome.rested = [t[1] for t in meta["transitions"]][-1] == "damp" and cycles is not None and cycles <= 2
        return WorldOutcome(outcome.code, outcome.expected, outcome.rested, outcome.meta_complete,
                            None if cycles is None else float(cycles))

    return WorldCase("second controller " + ("1 s into walking" if mid_session else "already on the bus"), run)


def _latched_case(clear: bool) -> WorldCase:
    def run(runs: Path, lockstep: bool) -> WorldOutcome:
        connect = Session.connect

        def latched_connect(session: Session) -> None:
            session.loop.bus.send(session.safety.brake())
            for _ in range(round(2 * ROBOT.can.command_timeout_ms / 1000 / session.mock.physics_dt)):
                session.mock.advance(session.mock.physics_dt)
            connect(session)

        Session.connect = latched_connect  # type: ignore[method-assign]
        try:
            code = run_session(_options(runs, lockstep, clear_timeouts=clear, mock_initial="hanging"))
        finally:
            Session.connect = connect  # type: ignore[method-assign]
        if clear:
            return _outcome(runs, code, 0, State.WALK)
        meta = _run_meta(runs)
        outcome = _outcome(runs, code, EXIT_CODES["hardware"], None)
        outcome.meta_complete &= "--clear-timeouts" in (meta.get("message") or "")
        return outcome

    return WorldCase("latched timeouts, " + ("--clear-timeouts" if clear else "no flag: refused"), run)


def world_cases() -> list[WorldCase]:
    return [*(_signal_case(s, state) for s in STOP_SIGNALS for state in AFTER),
            *(_disk_case(t) for t in (0.0, 1.0, 30.0)),
            _second_controller_case(False), _second_controller_case(True),
            _latched_case(False), _latched_case(True)]


HEADER = ("| case | sessions | exit as planned | rest then DAMP (refusals: nothing moved) | meta.json complete | "
          "figure (median / max) |\n|---|---|---|---|---|---|")


def world(sessions: int, lockstep: bool, runs: Path, only: list[str] | tuple[str, ...]) -> int:
    chosen = [c for c in world_cases() if not only or any(word in c.name for word in only)]
    print(f"the operator's world, {'lockstep' if lockstep else 'real time'}, {sessions} session(s) a case")
    print(HEADER, flush=True)
    for case in chosen:
        outcomes = []
        for index in range(sessions):
            folder = runs / f"{case.name.replace(' ', '-')}-{index}"
            folder.mkdir(parents=True)
            try:
                outcomes.append(case.run(folder, lockstep))
            except RuntimeError as exc:
                print(f"| {case.name} | - | {exc} | | | |", flush=True)
                break
        if len(outcomes) < sessions:
            continue
        figures = [o.figure for o in outcomes if o.figure is not None]
        figure = f"{statistics.median(figures):g} / {max(figures):g}" if figures else "-"
        n = len(outcomes)
        print(f"| {case.name} | {n} | {sum(o.code == o.expected for o in outcomes)}/{n} "
              f"(exit {outcomes[0].expected}) | {sum(o.rested for o in outcomes)}/{n} "
              f"| {sum(o.meta_complete for o in outcomes)}/{n} | {figure} |", flush=True)
    return 0

