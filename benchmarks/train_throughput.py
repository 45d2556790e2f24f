"""Training throughput on this machine: the environment alone, the learner alone, and PPO end to end.

    .venv/bin/python benchmarks/train_throughput.py [--layouts lean paper] [--envs 512] [--iterations 3]

Two sections, one owner each, meeting at `measure_env(cfg, robot, steps) -> steps/s`:
    ENVIRONMENT (owner: env)   HiWalkEnv stepping with zero actions: physics, rewards, observations.
    LEARNER (owner: learner)   the same runner and networks on the zero-cost NullVecEnv (rollout inference,
                               storage, PPO update), then end-to-end PPO on HiWalkEnv with its time split.
The floor: end-to-end steps/s >= 80% of 1 / (1/env + 1/learner), i.e. wiring the two together costs little.
Figures are env-steps (one policy step of one robot) per second of wall time.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from mujoco import batch as mujoco_batch

from hiwalk.robot import Robot, load_robot
from hiwalk.train.config import TrainConfig, apply_overrides, control_timing, preset
from hiwalk.train.env import HiWalkEnv
from hiwalk.train.null_env import null_env_for
from hiwalk.train.runner import HiWalkRunner
from hiwalk.train.threads import learner_threads

FLOOR = 0.8
RANDOMISED_FIELDS = ("geom_friction", "geom_solref", "body_mass", "body_inertia", "body_ipos", "actuator_gainprm",
                     "actuator_biasprm", "actuator_forcerange", "actuator_delay", "dof_damping", "dof_armature",
                     "dof_frictionloss")


# ------------------------------------------------------------------ ENVIRONMENT (owner: env)

def _actions(env: HiWalkEnv, kind: str, generator: torch.Generator) -> torch.Tensor:
    """"zero": the robots stand; "random": N(0, 1), an untrained policy: robots fall, reset, re-randomise."""
    if kind == "zero":
        return torch.zeros(env.num_envs, env.num_actions, device=env.device)
    return torch.randn(env.num_envs, env.num_actions, device=env.device, generator=generator)


def measure_env(cfg: TrainConfig, robot: Robot, steps: int, actions: str = "zero", compiled: bool = True) -> float:
    """HiWalkEnv steps/s (physics, rewards, observations, resets, randomisation) after a short warm-up."""
    env = HiWalkEnv(cfg, robot, device=cfg.runner.device, compiled=compiled)
    generator = torch.Generator(device=env.device).manual_seed(0)
    for _ in range(3):
        env.step(_actions(env, actions, generator))
    start = time.perf_counter()
    for _ in range(steps):
        env.step(_actions(env, actions, generator))
    return steps * env.num_envs / (time.perf_counter() - start)


def compare_env_to_physics(cfg: TrainConfig, robot: Robot, steps: int, actions: str = "zero",
                           chunk: int = 10, compiled: bool = True) -> tuple[float, float, float]:
    """(raw physics steps/s, env steps/s, the env's own physics steps/s), each the best of chunks of `chunk`
    policy steps taken in turns.

    Raw physics is mujoco.batch.Batch alone on the same model, simulations, threads, timestep and decimation,
    with targets set every policy step as the env sets them, and with the env's randomised dynamics (each
    simulation's masses, friction, gains, joint damping, armature and friction loss: friction loss alone adds
    constraints that cost about a fifth of the physics). Taking turns and keeping the best chunk makes the ratio
    robust to other load on the machine. The env's own physics is its backend's `step` timed inside the env's
    chunks: the same physics on the states the env really simulates (pushed, fallen, freshly reset robots,
    which cost more to simulate than the raw loop's), so env / own physics is what the env's own work costs.
    """
    timing = control_timing(cfg.env, robot)
    env = HiWalkEnv(cfg, robot, device=cfg.runner.device, compiled=compiled)
    generator = torch.Generator(device=env.device).manual_seed(0)
    for _ in range(3):  # the first step compiles
        env.step(_actions(env, actions, generator))
    physics_s = [0.0]
    step_physics = env.backend.step

    def timed_physics(nsteps: int) -> None:
        started = time.perf_counter()
        step_physics(nsteps)
        physics_s[0] += time.perf_counter() - started

    env.backend.step = timed_physics  # type: ignore[method-assign]
    batch = mujoco_batch.Batch(env.backend.model, cfg.env.num_envs, cfg.env.num_threads)
    for name in RANDOMISED_FIELDS:
        batch.expand(name)[:] = env.backend.model_field(name).double().numpy()
    batch.set_const(np.arange(cfg.env.num_envs))
    batch.reset(None, keyframe=env.backend.model.key("default").id)
    ctrl, qpos = batch.bind("ctrl"), batch.bind("qpos")
    default = env.backend.model.key("default").ctrl
    rng = np.random.default_rng(0)
    best_raw = best_env = best_own = 0.0
    physics_per_chunk = chunk * cfg.env.num_envs * timing.decimation
    for _ in range(max(1, steps // chunk)):
        start = time.perf_counter()
        for _ in range(chunk):
            ctrl[:] = default if actions == "zero" else default + 0.25 * rng.standard_normal(ctrl.shape)
            batch.step(nstep=timing.decimation)
            fallen = np.flatnonzero(qpos[:, 2] < cfg.env.fall_height)
            if fallen.size:
                batch.reset(fallen, keyframe=env.backend.model.key("default").id)
        best_raw = max(best_raw, physics_per_chunk / (time.perf_counter() - start))
        physics_s[0] = 0.0
        start = time.perf_counter()
        for _ in range(chunk):
            env.step(_actions(env, actions, generator))
        rate = chunk * cfg.env.num_envs / (time.perf_counter() - start)
        if rate > best_env:
            best_env, best_own = rate, physics_per_chunk / physics_s[0]
    return best_raw, best_env, best_own


def report_env(cfg: TrainConfig, robot: Robot, steps: int, env_counts: list[int], compiled: bool = True) -> bool:
    """Print environment vs physics throughput per number of envs; True if every ratio is at the floor.

    The floor applies to the env against its own physics (what the env adds to the physics it runs); the ratio
    to the raw loop's physics is printed beside it.
    """
    decimation = control_timing(cfg.env, robot).decimation
    threads = cfg.env.num_threads or os.cpu_count()
    print(f"ENVIRONMENT vs physics: {threads} physics threads, decimation {decimation}, layout "
          f"{cfg.observation.layout}, {'compiled' if compiled else 'eager'}; physics steps/s; env physics = env "
          f"steps/s x {decimation}; best of interleaved chunks")
    print(f"{'envs':>6} {'actions':8} {'raw loop':>10} {'env own':>10} {'env':>10} {'env/own':>8} "
          f"{'env/raw':>8}")
    ok = True
    for num_envs in env_counts:
        for actions in ("zero", "random"):
            sized = apply_overrides(cfg, [f"env.num_envs={num_envs}"])
            raw, env, own = compare_env_to_physics(sized, robot, steps, actions, compiled=compiled)
            env_physics = env * decimation
            ratio = env_physics / own
            ok &= ratio >= FLOOR
            print(f"{num_envs:6} {actions:8} {raw:10,.0f} {own:10,.0f} {env_physics:10,.0f} {ratio:8.2f} "
                  f"{env_physics / raw:8.2f}{'' if ratio >= FLOOR else '  below the floor'}", flush=True)
    return ok


# ------------------------------------------------------------------ LEARNER (owner: learner)

def measure_runner(cfg: TrainConfig, robot: Robot, iterations: int, null: bool, compiled: bool = True
                   ) -> tuple[float, float, float]:
    """(steps/s, collect s, learn s) per iteration, median over `iterations` after one warm-up iteration."""
    env = null_env_for(cfg, robot) if null else HiWalkEnv(cfg, robot, device=cfg.runner.device, compiled=compiled)
    with tempfile.TemporaryDirectory() as run_dir, contextlib.redirect_stdout(io.StringIO()):
        runner = HiWalkRunner(env, cfg, robot, Path(run_dir), run_name="null" if null else "env")
        runner.learn(iterations + 1)
        runner.close()
    collect, learn = (statistics.median(t[i] for t in runner.logger.timings[1:]) for i in (0, 1))
    return runner.env_steps_per_iteration / (collect + learn), collect, learn


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--layouts", nargs="+", default=["lean", "paper"], choices=["lean", "paper"])
    parser.add_argument("--arch", default="lstm")
    parser.add_argument("--envs", type=int, default=512)
    parser.add_argument("--iterations", type=int, default=3)
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--env-only", action="store_true", help="only the environment vs raw physics table")
    parser.add_argument("--env-counts", nargs="+", type=int, default=[512, 2048], help="with --env-only")
    parser.add_argument("--torch-threads", type=int, default=0,
                        help="as hiwalk-train's (0: every core, half on a busy machine)")
    parser.add_argument("--eager", action="store_true",
                        help="the env without torch.compile (hiwalk-train --eager; the tests' env)")
    args = parser.parse_args()
    learner_threads(args.torch_threads)
    robot = load_robot()
    if args.env_only:
        cfg = apply_overrides(preset("default"), [f"observation.layout={args.layouts[0]}", *args.overrides])
        steps = cfg.runner.num_steps_per_env * args.iterations
        return 0 if report_env(cfg, robot, steps, args.env_counts, compiled=not args.eager) else 1
    rows = []
    for layout in args.layouts:
        cfg = apply_overrides(preset("default"), [
            f"observation.layout={layout}", f"model.arch={args.arch}", f"env.num_envs={args.envs}",
            f"runner.save_interval={10 * args.iterations}", *args.overrides])
        steps = cfg.runner.num_steps_per_env
        # A fresh policy acts like noise and its robots fall: the env's "random" case is the fair reference.
        env_rate = measure_env(cfg, robot, steps * args.iterations, actions="random", compiled=not args.eager)
        learner_rate, learner_collect, learner_learn = measure_runner(cfg, robot, args.iterations, null=True)
        e2e_rate, e2e_collect, e2e_learn = measure_runner(cfg, robot, args.iterations, null=False,
                                                          compiled=not args.eager)
        predicted = 1.0 / (1.0 / env_rate + 1.0 / learner_rate)
        rows.append((layout, env_rate, learner_rate, learner_collect, learner_learn, e2e_rate, e2e_collect,
                     e2e_learn, predicted))
    print(f"\n{args.arch}, {args.envs} envs x {cfg.runner.num_steps_per_env} steps, "
          f"{cfg.algorithm.num_learning_epochs} epochs x {cfg.algorithm.num_mini_batches} mini-batches, "
          f"{torch.get_num_threads()} torch threads (env-steps/s; times per iteration)")
    print(f"{'layout':7} {'env':>8} {'learner':>8} {'(infer/update s)':>17} {'end2end':>8} "
          f"{'(collect/update s)':>19} {'predicted':>9} {'ratio':>6}")
    ok = True
    for layout, env_rate, lr, lc, ll, er, ec, el, predicted in rows:
        ratio = er / predicted
        ok &= ratio >= FLOOR
        print(f"{layout:7} {env_rate:8,.0f} {lr:8,.0f} {lc:8.2f}/{ll:<8.2f} {er:8,.0f} {ec:9.2f}/{el:<9.2f} "
              f"{predicted:9,.0f} {ratio:6.2f}{'' if ratio >= FLOOR else '  below the floor'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
