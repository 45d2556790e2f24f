"""How well hiwalk-sysid recovers a hidden motor model from one excitation run on the mock, and how long it takes.

    .venv/bin/python benchmarks/sysid_recovery.py [--seed 0] [--seconds 60] [--out /tmp/sysid_recovery]
    .venv/bin/python benchmarks/sysid_recovery.py --walking [--seed 0] [--seconds 60]

Draws a motor model per motor model of robot.yaml away from its values (armature and damping x0.5-2, Coulomb
friction x0.5-2 of REFERENCE_FRICTION_NM since robot.yaml's is 0, delay 0-10 ms, gain x0.8-1.2 on kp and kd
together), writes it as an actuator file, runs `hiwalk-deploy --mock --lockstep --initial hanging --excite
--actuators` for `--seconds` of excitation, then `hiwalk-sysid` on the run folder (timed: the floor is 5 min on
2 cores), and prints every term's truth, identified value, 95 % interval and error against the floors (15 % for
armature, damping and friction, 1 ms for the delay), and the position RMS error before and after (floor: 3x).

--walking records a walking run instead (the shipped policy on the standing mock with the same hidden model,
policies/demo_commands.yaml, `--seconds` of walking) and holds the walking run's floors: armature, damping and
friction within 30 %, the delay within 1 ms; it prints the torque imbalance over the contact-free cycles before
and after (no floor: a walking run has no simulation to compare positions with).

The delay hiwalk-sysid reports is the log's: from a cycle's record to its target acting. On the lockstep mock
that is the motor's transport delay, rounded to the mock's physics step, plus one step (the replies a cycle
records carry the state of the step before its command goes out): the truth printed is that.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import yaml

from hiwalk.deploy.excitation import ExcitationConfig
from hiwalk.deploy.loop import LoopConfig
from hiwalk.deploy.session import Session, SessionOptions, run_to_end
from hiwalk.robot import load_robot
from hiwalk.sysid.cli import main as sysid_main

REFERENCE_FRICTION_NM = 0.1
PHYSICS_DT = 0.001  # the mock's
FLOORS = {"armature": 0.15, "damping": 0.15, "frictionloss": 0.15}
WALKING_FLOOR = 0.30
DEMO_COMMANDS = Path(__file__).resolve().parent.parent / "policies" / "demo_commands.yaml"
DELAY_FLOOR_S = 0.001


def hidden_model(robot, rng: np.random.Generator) -> dict[str, dict[str, float]]:
    """Per motor model, the terms of an actuator file, drawn away from robot.yaml's."""
    hidden = {}
    for name, motor in sorted(robot.motor_models.items()):
        gain = float(rng.uniform(0.8, 1.2))
        hidden[name] = {"armature": motor.armature * float(rng.uniform(0.5, 2.0)),
                        "damping": motor.damping * float(rng.uniform(0.5, 2.0)),
                        "frictionloss": REFERENCE_FRICTION_NM * float(rng.uniform(0.5, 2.0)),
                        "kp_scale": gain, "kd_scale": gain, "delay_s": float(rng.uniform(0.0, 0.010))}
    return hidden


def excitation_run(robot, actuators: Path, runs: Path, seconds: float) -> Path:
    options = SessionOptions(mock=True, lockstep=True, mock_initial="hanging", mock_actuators=actuators,
                             can=",".join(f"sysid-bench-{p}" for p in robot.can.ports), runs=runs,
                             passive_time=0.02, stand_time=1.5, rest_time=0.0,
                             excite=ExcitationConfig(duration_s=seconds), loop=LoopConfig(damp_hold_s=0.06))
    return _finished(Session(options))


def walking_run(robot, actuators: Path, runs: Path, seconds: float) -> Path:
    """The shipped policy walking the demo script on the standing mock for `seconds` after its 2 s stand."""
    options = SessionOptions(mock=True, lockstep=True, mock_actuators=actuators, command=str(DEMO_COMMANDS),
                             can=",".join(f"sysid-walk-{p}" for p in robot.can.ports), runs=runs, rest_time=0.0,
                             loop=LoopConfig(damp_hold_s=0.06, duration_s=seconds + 4.0))
    return _finished(Session(options))


def _finished(session: Session) -> Path:
    if (code := run_to_end(session)) != "finished":
        sys.exit(f"the run ended {code}: {session.folder}")
    assert session.folder is not None
    return session.folder


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--seconds", type=float, default=60.0, help="of excitation")
    p.add_argument("--out", type=Path, default=Path("/tmp/sysid_recovery"))
    p.add_argument("--run", type=Path, help="a run already made with this seed's hidden model (and --walking's kind)")
    p.add_argument("--walking", action="store_true", help="a walking run instead of an excitation")
    args = p.parse_args()
    kind = "walking" if args.walking else "excitation"
    floors = dict.fromkeys(FLOORS, WALKING_FLOOR) if args.walking else FLOORS
    robot = load_robot()
    hidden = hidden_model(robot, np.random.default_rng(args.seed))
    args.out.mkdir(parents=True, exist_ok=True)
    actuators = args.out / f"hidden_{args.seed}.yaml"
    actuators.write_text(yaml.safe_dump({"motors": hidden}, sort_keys=True))
    if args.run is None:
        started = time.perf_counter()
        record = walking_run if args.walking else excitation_run
        run = record(robot, actuators, args.out / "runs", args.seconds)
        print(f"{kind} run: {run} ({time.perf_counter() - started:.0f} s)")
    else:
        run = args.run
    out = args.out / f"sysid_{kind}_{args.seed}"
    started = time.perf_counter()
    code = sysid_main([str(run), "--out", str(out)])
    elapsed = time.perf_counter() - started
    if code:
        return code
    identified = yaml.safe_load((out / "identified.yaml").read_text())
    values, intervals = identified["motors"], identified["identification"]["intervals_95"]
    print(f"\nhiwalk-sysid on {args.seconds:g} s of {kind}: {elapsed:.0f} s wall (floor 300 s)")
    print(f"{'motor':8} {'term':12} {'truth':>10} {'identified':>11} {'95% +-':>9} {'error':>9}  floor")
    met = True
    for model, truth in hidden.items():
        rows = [(term, truth[term], values[model][term], intervals[model][term]) for term in floors]
        applied_delay = round(truth["delay_s"] / PHYSICS_DT) * PHYSICS_DT + PHYSICS_DT
        rows.append(("gain", truth["kp_scale"], values[model]["kp_scale"], intervals[model]["kp_scale"]))
        rows.append(("delay_s", applied_delay, values[model]["delay_s"], intervals[model]["delay_s"]))
        for term, want, got, interval in rows:
            if term == "delay_s":
                error, ok = f"{(got - want) * 1e3:+.2f} ms", abs(got - want) <= DELAY_FLOOR_S
            else:
                relative = (got - want) / want
                error, ok = f"{relative * 100:+.1f} %", abs(relative) <= floors.get(term, np.inf)
            met &= ok
            floor = "ok" if ok else "MISSED"
            if term == "gain":
                floor = "-"
            print(f"{model:8} {term:12} {want:10.5g} {got:11.5g} {interval:9.2g} {error:>9}  {floor}")
    if args.walking:
        rms = identified["identification"]["torque_rms_nm"]
        print(f"torque imbalance RMS over the contact-free cycles: {rms['before']:.4f} N m before, "
              f"{rms['after']:.4f} N m after; cycles per motor model {identified['identification']['free_cycles']}")
        met &= elapsed < 300.0
        print("every floor met" if met else "a floor was missed")
        return 0 if met else 1
    rms = identified["identification"]["position_rms_rad"]
    ratio = rms["before"] / rms["after"]
    print(f"position RMS error: {rms['before'] * 1e3:.3f} mrad before, {rms['after'] * 1e3:.3f} mrad after "
          f"({ratio:.1f}x, floor 3x)")
    met &= ratio >= 3.0 and elapsed < 300.0
    print("every floor met" if met else "a floor was missed")
    return 0 if met else 1


if __name__ == "__main__":
    sys.exit(main())
