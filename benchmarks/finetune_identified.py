"""The shipped policy against a fine-tune of it on identified motor centres, both on the hidden-truth mock.

    .venv/bin/python benchmarks/finetune_identified.py --actuators HIDDEN.yaml \
        --policies policies/hi_lstm.onnx runs/ft/latest.onnx [--command policies/demo_commands.yaml] [--out DIR]

HIDDEN.yaml is the motor model the mock runs on (benchmarks/sysid_recovery.py writes one per seed,
`hidden_<seed>.yaml`; the fine-tune trained on hiwalk-sysid's identification of it, docs/sysid.md step 5). Each
policy runs the README's demo on the lockstep mock as the README starts it, `hiwalk-deploy --mock --lockstep
--actuators HIDDEN --command ... --duration 65` (its exit code is the demo's); the mock is deterministic (no
faults, its seed 0), so the two runs differ by the policy alone. Each run folder is scored with hiwalk-eval --run's
metrics (hiwalk.eval.report.evaluate_run: the yaw-rate tracking error from the IMU gyro over gait cycles, the
gait, a fall) and, per command segment of the script, the same yaw-rate tracking error over that segment's
cycles. The robot measures no base velocity, so neither does a deploy run: there is no vx or vy tracking here.
Prints both policies' figures side by side; exit code 1 when the fine-tune's demo fails or tracks worse overall
than the shipped one.
"""

from __future__ import annotations

import argparse
import math
import subprocess
import sys
from pathlib import Path

import numpy as np

from hiwalk.deploy.telemetry import read_cycles, read_meta
from hiwalk.eval.metrics import cycle_mean, mean_tracking_error, steps_of, tracking_mask
from hiwalk.eval.report import evaluate_run

DEPLOY = Path(sys.executable).with_name("hiwalk-deploy")
SHOWN = ("yaw_rate_tracking_error", "fall_rate", "arm_leg_correlation_left", "arm_leg_correlation_right",
         "hip_swing_symmetry_index")


def demo(policy: Path, actuators: Path, command: Path, runs: Path, duration: float) -> tuple[int, Path | None]:
    """hiwalk-deploy's exit code and the run folder it wrote."""
    runs.mkdir(parents=True, exist_ok=True)
    before = set(runs.iterdir())
    done = subprocess.run([str(DEPLOY), "--mock", "--lockstep", "--actuators", str(actuators), "--command",
                           str(command), "--duration", str(duration), "--policy", str(policy), "--runs",
                           str(runs)],
                          capture_output=True, text=True)
    if done.returncode:
        print(f"{policy}: hiwalk-deploy exit {done.returncode}: {done.stderr.strip().splitlines()[-1:]}")
    made = sorted(set(runs.iterdir()) - before)
    return done.returncode, made[-1] if made else None


def segment_errors(folder: Path) -> list[tuple[tuple[float, float, float], float, float]]:
    """(command, seconds walked, yaw-rate tracking error) per stretch of one command while walking."""
    meta, cycles = read_meta(folder), read_cycles(folder)
    policy = meta["policy_metadata"]
    dt = 1.0 / policy["policy_rate_hz"]
    walking = cycles["state"] == meta["states"].index("walk")
    command = cycles["command"].astype(float)
    gyro = cycle_mean(cycles["imu_gyro"][:, 2:3].astype(float), steps_of(policy["cycle_time"], dt))[:, 0]
    scored = tracking_mask(walking[:, None], command[:, None], dt)[:, 0]
    key = np.where(walking[:, None], np.nan_to_num(command, nan=np.inf), np.inf)
    starts = np.flatnonzero(np.r_[True, (key[1:] != key[:-1]).any(1)])
    rows = []
    for start, end in zip(starts, [*starts[1:], len(key)], strict=True):
        if not walking[start]:
            continue
        inside = np.zeros_like(scored)
        inside[start:end] = True
        error = mean_tracking_error(gyro, command[:, 2], dt, scored & inside)
        rows.append((tuple(command[start].round(3)), (end - start) * dt, error))
    return rows


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--actuators", type=Path, required=True, help="the hidden motor model the mock runs on")
    p.add_argument("--policies", type=Path, nargs=2, required=True, metavar=("SHIPPED", "FINE_TUNED"))
    p.add_argument("--command", type=Path, default=Path("policies/demo_commands.yaml"))
    p.add_argument("--duration", type=float, default=65.0, help="s, as the README's demo (the script is 60 s)")
    p.add_argument("--out", type=Path, default=Path("/tmp/finetune_identified"))
    args = p.parse_args()
    results = []
    for i, policy in enumerate(args.policies):
        code, folder = demo(policy, args.actuators, args.command, args.out / f"policy_{i}",
                            args.duration)
        if folder is None:
            print(f"{policy}: no run folder")
            return 1
        report = evaluate_run(folder)
        results.append((code, folder, report.metrics, report.details, segment_errors(folder)))
        print(f"{policy}: exit {code}, {folder}")

    names = ("shipped", "fine-tuned")
    print(f"\n{'':34} {names[0]:>12} {names[1]:>12}")
    print(f"{'hiwalk-deploy exit code':34} {results[0][0]:>12} {results[1][0]:>12}")
    print(f"{'walking (s)':34} {results[0][3]['walking_s']:>12.1f} {results[1][3]['walking_s']:>12.1f}")
    print(f"{'safety trips':34} {len(results[0][3]['trips']):>12} {len(results[1][3]['trips']):>12}")
    for name in SHOWN:
        print(f"{name:34} {results[0][2][name]:>12.4f} {results[1][2][name]:>12.4f}")
    print("\nyaw-rate tracking error per command segment (rad/s, IMU gyro over a gait cycle, after 1 s settling)")
    print(f"{'command vx, vy, wz':24} {'s':>5} {names[0]:>12} {names[1]:>12}")
    for (command, seconds, shipped), (_, _, tuned) in zip(results[0][4], results[1][4], strict=False):
        print(f"{', '.join(f'{v:+.2f}' for v in command):24} {seconds:5.1f} {shipped:12.4f} {tuned:12.4f}")
    shipped_error, tuned_error = (r[2]["yaw_rate_tracking_error"] for r in results)
    met = results[1][0] == 0 and not math.isnan(tuned_error) and tuned_error <= shipped_error
    print("\nthe fine-tune walks the demo (exit 0) and tracks no worse: " + ("yes" if met else "NO"))
    return 0 if met else 1


if __name__ == "__main__":
    sys.exit(main())
