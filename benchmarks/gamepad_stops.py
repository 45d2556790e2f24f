"""The gamepad's stops on the mock, seed after seed: letting go of the deadman at 0.6 m/s, and a pad unplugged
mid-walk.

    .venv/bin/python benchmarks/gamepad_stops.py [--seeds 10] [--kinds deadman unplug]

One lockstep session per seed and kind through the whole deploy stack (`Session`, the shipped policy, virtual
bus, `--command gamepad` replaying a generated pad stream, every step left to the operator): the stand chord,
the walk chord after 3 s, the left stick pushed for vx 0.6 m/s, then after a walk of 2.5-4.5 s (the seed draws
it, and with it the gait phase) the deadman is let go (`deadman`) or the pad goes away (`unplug`: PAD_GONE, as
the reader reports a device that vanished). Printed per session: the command and
the base's speed (the simulation's own) when the pad let go, how long from then until the policy handed over
(both feet standing: STOP ends), until the base's speed stayed under 0.1 m/s, the lowest pelvis and largest
tilt, and the state the session holds 2 s after that. Standing: tilt under 0.3 rad and pelvis over 0.35 m
throughout, and STAND (deadman: within 1.5 s of letting go) or REST (unplug: come to rest, held) at the end.
"""

from __future__ import annotations

import json
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

from hiwalk.cli_args import OneLineParser
from hiwalk.deploy.gamepad import GamepadOptions, load_mapping
from hiwalk.deploy.session import Session, SessionOptions
from hiwalk.deploy.state_machine import State
from hiwalk.robot import load_robot
from hiwalk.shipped import DEFAULT_POLICY

KINDS = ("deadman", "unplug")
SPEED = 0.6  # m/s, the floor's
STOP_WITHIN_S = 1.5
STILL_MPS = 0.1
FALLEN_RAD, FALLEN_M = 0.3, 0.35
BUTTONS = ("BTN_TL", "BTN_TR", "BTN_SOUTH", "BTN_EAST", "BTN_SELECT", "BTN_START", "ABS_Z", "ABS_RZ")


def stick_for(speed: float) -> float:
    """The raw ABS_Y that asks for `speed` forward with the default mapping (its dead zone, the policy's 0.8)."""
    mapping = load_mapping()
    push = mapping.dead_zone + speed / 0.8 * (1.0 - mapping.dead_zone)
    low, high = mapping.axes.vx.range
    return -(push * (high - low) + low + high) / 2.0  # inverted: up is negative


def stream(kind: str, walk_s: float) -> list[list]:
    rows = [[0.0, "PAD_BACK", 1], *([0.0, code, 0] for code in (*BUTTONS, "ABS_X", "ABS_Y", "ABS_RX"))]
    rows += [[0.004, "ABS_Z", 255], [0.008, "ABS_RZ", 255], [0.012, "BTN_START", 1], [0.1, "BTN_START", 0],
             [0.12, "ABS_Z", 0], [0.12, "ABS_RZ", 0]]  # stand
    rows += [[3.0, "ABS_Z", 255], [3.02, "ABS_RZ", 255], [3.1, "BTN_TL", 1], [3.2, "ABS_Z", 0], [3.2, "ABS_RZ", 0],
             [3.3, "ABS_Y", round(stick_for(SPEED))]]  # walk, push forward
    release = 3.3 + walk_s
    rows.append([round(release, 3), "BTN_TL", 0] if kind == "deadman" else [round(release, 3), "PAD_GONE", 0])
    return rows


def tilt(data) -> float:
    x, y = data.qpos[4:6]
    return math.acos(min(1.0, 1.0 - 2.0 * (x * x + y * y)))


def run(kind: str, seed: int, folder: Path) -> dict:
    robot = load_robot()
    walk_s = float(np.random.default_rng(seed).uniform(2.5, 4.5))
    path = folder / f"{kind}-{seed}.jsonl"
    path.write_text(json.dumps({"t": 0.0, "kind": "pad", "events": stream(kind, walk_s)}) + "\n")
    release_at = 3.3 + walk_s
    options = SessionOptions(policy=DEFAULT_POLICY, can=",".join(f"stops-{kind}-{seed}-{p}" for p in robot.can.ports),
                             mock=True, lockstep=True, command="gamepad", gamepad=GamepadOptions(str(path)),
                             passive_time=None, stand_time=None, rest_time=None, runs=folder / "runs", seed=seed)
    session = Session(options)
    out: dict = {"kind": kind, "seed": seed, "walk_s": walk_s}
    try:
        session.open()
        session.connect()
        loop, data = session.loop, session.mock.data
        heights, tilts, still_since, settled_at = [], [], None, None
        while True:
            assert loop.step(), loop.machine.history[-1].cause
            elapsed = loop.clock.now() - loop.started_at
            speed = float(np.hypot(*data.qvel[:2]))
            if elapsed >= release_at:
                if "speed" not in out:
                    out["speed"], out["command"] = speed, float(session.commands.logic.sticks()[0])
                heights.append(float(data.qpos[2]))
                tilts.append(tilt(data))
                still_since = (still_since or elapsed) if speed < STILL_MPS else None
            state = loop.machine.state
            if settled_at is None and state in (State.STAND, State.REST) and elapsed > release_at:
                settled_at = elapsed
            if (settled_at is not None and elapsed - settled_at >= 2.0) or elapsed > release_at + 15.0:
                break
        history = loop.machine.history
        stop = next(t for t in history if t.source is State.STOP)
        out.update(handover_s=stop.time - loop.started_at - release_at,
                   still_s=(still_since - release_at) if still_since is not None else math.nan,
                   min_height=min(heights), max_tilt=max(tilts), state=loop.machine.state.value,
                   path=" ".join(t.target.value for t in history if t.time - loop.started_at >= release_at - 0.03))
    finally:
        session.close("finished", None)
    upright = out["max_tilt"] < FALLEN_RAD and out["min_height"] > FALLEN_M
    if kind == "deadman":
        out["ok"] = upright and out["state"] == "stand" and out["handover_s"] <= STOP_WITHIN_S
    else:
        out["ok"] = upright and out["state"] == "rest"
    return out


def main(argv: list[str] | None = None) -> int:
    parser = OneLineParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--kinds", nargs="+", choices=KINDS, default=list(KINDS))
    args = parser.parse_args(argv)
    print(f"{'kind':<8}{'seed':>5}{'walk s':>8}{'cmd':>6}{'speed':>7}{'hand-over s':>13}{'still s':>9}"
          f"{'min z':>7}{'tilt':>6}  after letting go -> held{'':>8}ok")
    failed = 0
    with tempfile.TemporaryDirectory() as scratch:
        for kind in args.kinds:
            results = [run(kind, seed, Path(scratch)) for seed in range(args.seeds)]
            for r in results:
                print(f"{r['kind']:<8}{r['seed']:>5}{r['walk_s']:>8.2f}{r['command']:>6.2f}{r['speed']:>7.2f}"
                      f"{r['handover_s']:>13.2f}{r['still_s']:>9.2f}{r['min_height']:>7.3f}{r['max_tilt']:>6.2f}"
                      f"  {r['path']} -> {r['state']:<6}  {'yes' if r['ok'] else 'NO'}", flush=True)
            good = sum(r["ok"] for r in results)
            failed += len(results) - good
            worst = max(r["handover_s"] for r in results)
            what = (f"standing within {STOP_WITHIN_S:g} s" if kind == "deadman" else "come to rest, held, standing")
            print(f"{kind}: {good} of {len(results)} {what}; hand-over at most {worst:.2f} s after letting go")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
