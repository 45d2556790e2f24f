"""What the terrain costs: the training environment's physics env-steps/s on the terrain against hi.xml's plane,
in one run, taken in turns.

    .venv/bin/python benchmarks/terrain_throughput.py [--envs 256] [--steps 100] [--rounds 2] [--threads 1]
                                                      [--set terrain.levels=10 ...]

Both environments are the training's (`default` preset, its randomisation, eager), one with `terrain.enabled`
(the default terrain table: every type, levels spread as the curriculum starts them, `start_levels` set to all
levels so that the hardest tiles count too). Each round steps both for --steps policy steps with zero actions
(robots standing where they started) and with random actions (an untrained policy: robots fall and restart),
timing the physics (`backend.step`, the decimation's physics steps) and the whole env step in this process's CPU
time (`time.process_time`, every thread of it), so that other work on a shared machine does not count. Prints
env-steps/s per CPU second (the best round of each) and the ratio of cost per env-step, terrain over flat: the
floor is 1.5.
"""

from __future__ import annotations

import argparse
import time

import torch

from hiwalk.robot import load_robot
from hiwalk.train.config import apply_overrides, preset
from hiwalk.train.env import HiWalkEnv

SCENARIOS = ("standing", "random")


def measure(env: HiWalkEnv, steps: int, scenario: str, generator: torch.Generator) -> tuple[float, float]:
    """(physics env-steps/s, whole env-steps/s) over `steps` policy steps."""
    physics_s = 0.0
    step = env.backend.step

    def timed_step(nsteps: int) -> None:
        nonlocal physics_s
        start = time.process_time()
        step(nsteps)
        physics_s += time.process_time() - start

    env.backend.step = timed_step  # type: ignore[method-assign]
    try:
        start = time.process_time()
        for _ in range(steps):
            actions = torch.zeros(env.num_envs, env.num_actions) if scenario == "standing" else \
                torch.randn(env.num_envs, env.num_actions, generator=generator)
            env.step(actions)
        total_s = time.process_time() - start
    finally:
        env.backend.step = step  # type: ignore[method-assign]
    n = steps * env.num_envs
    return n / physics_s, n / total_s


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=256)
    parser.add_argument("--steps", type=int, default=100, help="policy steps per measurement")
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--threads", type=int, default=1, help="physics threads (env.num_threads)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="terrain settings for the terrain env, e.g. --set terrain.horizontal_scale=0.1")
    args = parser.parse_args()
    torch.set_num_threads(1)
    robot = load_robot()
    base = [f"env.num_envs={args.envs}", f"env.num_threads={args.threads}"]
    flat_cfg = apply_overrides(preset("default"), base)
    terrain_cfg = apply_overrides(preset("default"), [*base, "terrain.enabled=true", *args.overrides])
    terrain_cfg = apply_overrides(terrain_cfg, [f"terrain.start_levels={terrain_cfg.terrain.levels}"])
    envs = {"flat": HiWalkEnv(flat_cfg, robot, seed=0), "terrain": HiWalkEnv(terrain_cfg, robot, seed=0)}
    generator = torch.Generator().manual_seed(0)
    best: dict[tuple[str, str], tuple[float, float]] = {}
    for _ in range(args.rounds):
        for scenario in SCENARIOS:
            for name, env in envs.items():
                rates = measure(env, args.steps, scenario, generator)
                old = best.get((name, scenario), (0.0, 0.0))
                best[name, scenario] = (max(old[0], rates[0]), max(old[1], rates[1]))
    t = terrain_cfg.terrain
    print(f"{args.envs} envs, {args.threads} physics thread(s), {args.steps} policy steps x {args.rounds} rounds; "
          f"terrain {t.levels} x {t.columns} tiles of {t.tile_size:g} m, {t.horizontal_scale:g} m samples")
    print(f"{'actions':<9} {'ground':<8} {'physics env-steps/s':>20} {'env-steps/s':>12} {'physics cost x flat':>20}")
    for scenario in SCENARIOS:
        for name in envs:
            physics, whole = best[name, scenario]
            ratio = best["flat", scenario][0] / physics
            print(f"{scenario:<9} {name:<8} {physics:>20,.0f} {whole:>12,.0f} {ratio:>20.2f}")


if __name__ == "__main__":
    main()
