"""Raw physics throughput of the Hi model: mujoco.batch.Batch stepping hi.xml, nothing else.

    .venv/bin/python benchmarks/physics_throughput.py [--envs 512] [--seconds 3] [--timestep 0.005]

Prints physics steps/s on 1 and 2 threads for three kinds of PD targets, changed every policy step as a
policy would: `standing` (the default pose), `walking` (per-joint sines at the gait frequency, 0.3 rad, random
phases per simulation), `random` (default + 0.25 * N(0, 1) per joint, an untrained policy: robots fall).
Simulations whose pelvis drops below 0.3 m restart from the default keyframe. Each figure is the best of
--rounds runs, interleaved, so that other load on the machine disturbs the comparison less.
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np
from mujoco import batch as mujoco_batch

from hiwalk.robot import load_robot

SCENARIOS = ("standing", "walking", "random")
GAIT_CYCLE_S = 0.5
FALL_HEIGHT = 0.3


def raw_steps_per_second(model: mujoco.MjModel, num_envs: int, num_threads: int, decimation: int,
                         scenario: str, seconds: float, seed: int = 0) -> float:
    """Physics steps per second (all simulations together) with targets updated every `decimation` steps."""
    rng = np.random.default_rng(seed)
    batch = mujoco_batch.Batch(model, num_envs, num_threads)
    key = model.key("default").id
    batch.reset(None, keyframe=key)
    qpos, ctrl = batch.bind("qpos"), batch.bind("ctrl")
    default = model.key_ctrl[key].copy()
    phases = rng.uniform(0, 2 * np.pi, (num_envs, model.nu))
    policy_dt = decimation * model.opt.timestep
    steps, policy_step = 0, 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        if scenario == "standing":
            ctrl[:] = default
        elif scenario == "walking":
            ctrl[:] = default + 0.3 * np.sin(2 * np.pi * policy_step * policy_dt / GAIT_CYCLE_S + phases)
        else:
            ctrl[:] = default + 0.25 * rng.standard_normal((num_envs, model.nu))
        batch.step(nstep=decimation)
        fallen = np.flatnonzero(qpos[:, 2] < FALL_HEIGHT)
        if fallen.size:
            batch.reset(fallen, keyframe=key)
        steps += num_envs * decimation
        policy_step += 1
    return steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=512)
    parser.add_argument("--seconds", type=float, default=3.0, help="per measurement")
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--timestep", type=float, default=None, help="default: robot.yaml's")
    args = parser.parse_args()
    robot = load_robot()
    model = mujoco.MjModel.from_xml_path(str(robot.mjcf_path))
    model.opt.timestep = args.timestep or robot.physics_timestep
    decimation = max(1, round(1.0 / (robot.policy_rate_hz * model.opt.timestep)))
    best: dict[tuple[str, int], float] = {}
    for _ in range(args.rounds):
        for scenario in SCENARIOS:
            for threads in (1, 2):
                rate = raw_steps_per_second(model, args.envs, threads, decimation, scenario, args.seconds)
                best[scenario, threads] = max(best.get((scenario, threads), 0.0), rate)
    print(f"hi.xml, {args.envs} simulations, timestep {model.opt.timestep * 1000:g} ms, targets every "
          f"{decimation} steps ({robot.policy_rate_hz:g} Hz), mujoco {mujoco.__version__}")
    print(f"{'targets':<10} {'threads':>7} {'physics steps/s':>16} {'x real time':>12} {'vs 1 thread':>12}")
    for scenario in SCENARIOS:
        for threads in (1, 2):
            rate = best[scenario, threads]
            print(f"{scenario:<10} {threads:>7} {rate:>16,.0f} {rate * model.opt.timestep:>12,.0f} "
                  f"{rate / best[scenario, 1]:>11.2f}x")


if __name__ == "__main__":
    main()
