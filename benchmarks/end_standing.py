"""Each kind of normal end of a session on the mock: is the robot still up 3 s after the end, and what happens
when the rest hold is released.

    .venv/bin/python benchmarks/end_standing.py [--walk 3.0 4.0 5.3] [--kinds duration script key sigint sigterm stand]

One lockstep session per kind and walking time, through the whole deploy stack (`Session`, the shipped policy,
virtual bus): the policy walks (0.4 m/s forward; the script also turns at 0.3 rad/s) for the given seconds, then
the session ends as that kind ends it: `--duration` running out, the command script's end row, the operator's
key `x` (Event.END), a real SIGINT or SIGTERM sent to this process (hiwalk-deploy's signal route), or, for
`stand`, key `x` after 2 s of standing without walking. Printed per session: when each end state began (seconds
after the end), pelvis height and base tilt (the simulation's own, pelvis z axis against vertical) 3 s after the
end, the lowest pelvis and the largest tilt before DAMP, how the session ended, and pelvis and tilt 3 s after the
rest hold was released (the motors braking). Fallen: tilt over 0.3 rad.
"""

from __future__ import annotations

import math
import os
import signal
import sys
import tempfile
from pathlib import Path

from hiwalk.cli_args import OneLineParser, positive_seconds
from hiwalk.deploy.loop import LoopConfig
from hiwalk.deploy.session import Session, SessionOptions
from hiwalk.deploy.signals import SignalLatch, SignalRequests
from hiwalk.deploy.state_machine import Event, State
from hiwalk.robot import load_robot
from hiwalk.shipped import DEFAULT_POLICY

KINDS = ("duration", "script", "key", "sigint", "sigterm", "stand")
AFTER_S = 3.0
FALLEN_RAD = 0.3
SIGNALS = {"sigint": signal.SIGINT, "sigterm": signal.SIGTERM}


def tilt(data) -> float:
    x, y = data.qpos[4:6]  # the base quaternion's x and y (w, x, y, z from qpos[3])
    return math.acos(min(1.0, 1.0 - 2.0 * (x * x + y * y)))


def session(kind: str, walk_s: float, folder: Path, index: int) -> dict:
    robot = load_robot()
    stand_s, ramp_s, passive_s = 1.0, 2.0, 0.02
    command, duration = "0.4,0,0", None
    if kind == "script":
        script = folder / "end.yaml"
        script.write_text(f"- {{time: 0, vx: 0.4, vy: 0, wz: 0.3}}\n- {{time: {walk_s}}}\n")
        command = str(script)
    if kind == "duration":
        duration = passive_s + ramp_s + stand_s + walk_s
    options = SessionOptions(policy=DEFAULT_POLICY, can=",".join(f"end-{index}-{p}" for p in robot.can.ports),
                             mock=True, lockstep=True, passive_time=passive_s,
                             stand_time=None if kind == "stand" else stand_s, rest_time=5.0,
                             runs=folder / "runs", command=command,
                             loop=LoopConfig(ramp_min_s=ramp_s, duration_s=duration))
    run = Session(options)
    signals = SignalLatch()
    try:
        run.open()
        run.connect()
        loop, data = run.loop, run.mock.data
        loop.commands = SignalRequests(loop.commands, signals)
        ended_at, rows = None, []
        waiting = State.STAND if kind == "stand" else State.WALK
        while True:
            due = ended_at is None and loop.machine.state is waiting \
                and loop.machine.time_in_state(loop.clock.now()) >= (2.0 if kind == "stand" else walk_s)
            if due and kind in SIGNALS:
                os.kill(os.getpid(), SIGNALS[kind])
            elif due and kind in ("key", "stand"):
                loop.request(Event.END, "key x")
            more = loop.step()
            if ended_at is None and loop.machine.ending is not None:
                ended_at = loop.clock.now()
            if ended_at is not None:
                rows.append((loop.clock.now() - ended_at, loop.machine.state, float(data.qpos[2]), tilt(data)))
            if not more:
                break
        for _ in range(round(AFTER_S / run.mock.physics_dt)):  # released: the motors brake
            run.mock.advance(run.mock.physics_dt)
        at = min(rows, key=lambda r: abs(r[0] - AFTER_S))
        before = [r for r in rows if r[1] is not State.DAMP]
        entered: dict[State, float] = {}
        for t, state, *_ in rows:
            entered.setdefault(state, t)
        return {"entered": entered, "at": at, "lowest": min(r[2] for r in before),
                "tilt_max": max(r[3] for r in before), "end": loop.machine.end_reason.value,
                "released": (float(data.qpos[2]), tilt(data))}
    finally:
        signals.restore()
        run.close("finished", None)


def main(argv: list[str] | None = None) -> int:
    p = OneLineParser(prog="end_standing.py", description=__doc__.split("\n")[0])
    p.add_argument("--walk", type=positive_seconds, nargs="+", default=[4.0], help="seconds walked before the end")
    p.add_argument("--kinds", nargs="+", choices=KINDS, default=list(KINDS))
    args = p.parse_args(argv)
    print("| end | walked s | STOP, SIT, REST, DAMP at (s after the end) | +3 s: state, pelvis m, tilt rad | "
          "lowest pelvis, largest tilt before DAMP | ended | 3 s after the release: pelvis, tilt |")
    print("|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory(prefix="hiwalk-end-") as directory:
        index = 0
        for kind in args.kinds:
            for walk_s in ([2.0] if kind == "stand" else args.walk):
                index += 1
                r = session(kind, walk_s, Path(directory), index)
                entered = ", ".join(f"{r['entered'][s]:.2f}" if s in r["entered"] else "-"
                                    for s in (State.STOP, State.SIT, State.REST, State.DAMP))
                _, state, pelvis, tilt_3 = r["at"]
                up = "up" if tilt_3 < FALLEN_RAD else "FALLEN"
                print(f"| {kind} | {walk_s:g} | {entered} | {state.value}, {pelvis:.3f}, {tilt_3:.3f} ({up}) | "
                      f"{r['lowest']:.3f}, {r['tilt_max']:.3f} | {r['end']} | "
                      f"{r['released'][0]:.3f}, {r['released'][1]:.3f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
