"""MuJoCo Warp throughput and agreement, in one run sized for a few minutes of one GPU:

    .venv/bin/python benchmarks/gpu_throughput.py                        # cuda:0: 1024 4096 8192 16384 envs
    .venv/bin/python benchmarks/gpu_throughput.py --device cpu --envs 16 64 --steps 5 --ppo-envs 16 \\
        --agreement-worlds 4                                             # a check on Warp's CPU device

Three tables, each figure in env-steps (one policy step of one robot) per second of wall time:
    physics      the Warp backend alone on randomised robots holding their pose (`nsteps` physics steps per
                 policy step, a CUDA graph on a GPU), and HiWalkEnv on it (physics, rewards, observations,
                 resets, randomisation) with zero actions;
    PPO          rsl-rl's PPO end to end with the LSTM actor-critic on HiWalkEnv (collect and update);
    agreement    the largest gap between the Warp and MuJoCo CPU batch trajectories over 1 s from the same
                 randomised robots, states and random targets (MuJoCo's batch on this machine's CPU).
The issue's floors on one H100-class GPU: PPO >= 100,000 env-steps/s at 8192 envs, the env alone >= 300,000.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import torch

from hiwalk.robot import Robot, load_robot
from hiwalk.train.backend import MujocoBatchBackend
from hiwalk.train.config import TrainConfig, apply_overrides, control_timing, preset
from hiwalk.train.env import DERIVED_FIELDS, HiWalkEnv
from hiwalk.train.randomization import DomainRandomizer, simulation_model
from hiwalk.train.runner import HiWalkRunner
from hiwalk.train.warp_backend import RANDOMIZED_FIELDS, MujocoWarpBackend

ENV_FLOOR, PPO_FLOOR = 300_000, 100_000   # env-steps/s at 8192 envs on one H100-class GPU (issue 16)


def synchronize(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def warp_config(num_envs: int, device: str, overrides: list[str]) -> TrainConfig:
    return apply_overrides(preset("default"), [f"env.num_envs={num_envs}", "env.backend=warp",
                                               f"runner.device={device}", *overrides])


def randomised_backends(cfg: TrainConfig, robot: Robot, with_batch: bool
                        ) -> tuple[MujocoWarpBackend, MujocoBatchBackend | None, torch.Tensor]:
    """The Warp backend on randomised robots and initial states, and MuJoCo's batch on the CPU given the same
    robots and states (copied: a generator on the GPU draws other numbers); returns the held controls too."""
    timing = control_timing(cfg.env, robot)
    model = simulation_model(robot, cfg.randomization, timing.physics_timestep)
    n = cfg.env.num_envs
    warp = MujocoWarpBackend(model, n, cfg.runner.device, DERIVED_FIELDS)
    randomizer = DomainRandomizer(cfg.randomization, robot, warp, timing.policy_dt,
                                  torch.Generator(device=warp.device).manual_seed(0))
    everyone = torch.arange(n, device=warp.device)
    randomizer.randomize(everyone)
    qpos, qvel = (state.cpu() for state in randomizer.initial_state(everyone))
    actuated = [int(model.jnt_qposadr[model.actuator_trnid[a, 0]]) for a in range(model.nu)]
    held = qpos[:, actuated]
    warp.reset(everyone, qpos.to(warp.device), qvel.to(warp.device), held.to(warp.device))
    if not with_batch:
        return warp, None, held
    batch = MujocoBatchBackend(model, n, 0, "cpu", DERIVED_FIELDS)
    on_cpu = everyone.cpu()
    for field in RANDOMIZED_FIELDS:
        batch.set_model_field(field, on_cpu, warp.model_field(field).cpu().double())
    batch.update_constants(on_cpu)
    batch.reset(on_cpu, qpos, qvel, held)
    return warp, batch, held


def _rate(step: Callable[[], None], device: str, warmups: int, steps: int, envs: int) -> float:
    """env-steps/s of `step()` over `steps` calls after `warmups`, the device synchronised around the timing."""
    for _ in range(warmups):
        step()
    synchronize(device)
    start = time.perf_counter()
    for _ in range(steps):
        step()
    synchronize(device)
    return steps * envs / (time.perf_counter() - start)


def physics_rate(cfg: TrainConfig, robot: Robot, steps: int) -> float:
    warp, _, held = randomised_backends(cfg, robot, with_batch=False)
    decimation = control_timing(cfg.env, robot).decimation
    warp.set_ctrl(held.float().to(warp.device))
    # two warm-ups: the first compiles, the second captures the graph
    return _rate(lambda: warp.step(decimation), warp.device, 2, steps, cfg.env.num_envs)


def env_rate(cfg: TrainConfig, robot: Robot, steps: int) -> float:
    env = HiWalkEnv(cfg, robot, device=cfg.runner.device)
    actions = torch.zeros(env.num_envs, env.num_actions, device=env.device)
    return _rate(lambda: env.step(actions), env.device, 3, steps, env.num_envs)


def ppo_rate(cfg: TrainConfig, robot: Robot, iterations: int) -> tuple[float, float, float]:
    """(env-steps/s, collect s, learn s) per iteration, medians over `iterations` after one warm-up."""
    env = HiWalkEnv(cfg, robot, device=cfg.runner.device)
    with tempfile.TemporaryDirectory() as run_dir, contextlib.redirect_stdout(io.StringIO()):
        runner = HiWalkRunner(env, cfg, robot, Path(run_dir), run_name="gpu")
        runner.learn(iterations + 1)
        runner.close()
    collect, learn = (statistics.median(t[i] for t in runner.logger.timings[1:]) for i in (0, 1))
    return runner.env_steps_per_iteration / (collect + learn), collect, learn


def agreement(cfg: TrainConfig, robot: Robot) -> dict[str, float]:
    """The largest gaps between the backends over 1 s of random targets, per field."""
    warp, batch, held = randomised_backends(cfg, robot, with_batch=True)
    assert batch is not None
    timing = control_timing(cfg.env, robot)
    generator = torch.Generator().manual_seed(1)
    gaps = dict.fromkeys(("qpos", "qvel", "site_xpos", "cfrc_ext", "actuator_force"), 0.0)
    for _ in range(round(1.0 / timing.policy_dt)):
        ctrl = (held + 0.3 * (torch.rand(held.shape, generator=generator, dtype=held.dtype) - 0.5)).float()
        warp.set_ctrl(ctrl.to(warp.device))
        batch.set_ctrl(ctrl)
        warp.step(timing.decimation)
        batch.step(timing.decimation)
        for field in gaps:
            gap = float((warp.read(field).cpu() - batch.read(field)).abs().max())
            gaps[field] = max(gaps[field], gap)
    return gaps


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--device", default="cuda:0" if torch.cuda.is_available() else "cpu")
    parser.add_argument("--envs", type=int, nargs="+", default=[1024, 4096, 8192, 16384])
    parser.add_argument("--steps", type=int, default=50, help="policy steps timed per count (default 50)")
    parser.add_argument("--ppo-envs", type=int, default=8192)
    parser.add_argument("--ppo-iterations", type=int, default=3, help="timed PPO iterations (default 3)")
    parser.add_argument("--agreement-worlds", type=int, default=64)
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args()
    robot = load_robot()
    started = time.perf_counter()
    device = torch.device(args.device)
    label = torch.cuda.get_device_name(device) if device.type == "cuda" else "Warp's CPU device"
    print(f"MuJoCo Warp on {args.device} ({label})")

    print(f"\n{'envs':>6} {'physics':>10} {'env':>10}   env-steps/s")
    for n in args.envs:
        cfg = warp_config(n, args.device, args.overrides)
        physics, env = physics_rate(cfg, robot, args.steps), env_rate(cfg, robot, args.steps)
        note = f"   floor {ENV_FLOOR:,}" if n == 8192 and device.type == "cuda" else ""
        print(f"{n:>6} {physics:>10,.0f} {env:>10,.0f}{note}", flush=True)

    cfg = warp_config(args.ppo_envs, args.device, [*args.overrides, "model.arch=lstm", "runner.logger=csv",
                                                   f"runner.save_interval={10 * args.ppo_iterations}"])
    rate, collect, learn = ppo_rate(cfg, robot, args.ppo_iterations)
    print(f"\nPPO, LSTM, {args.ppo_envs} envs x {cfg.runner.num_steps_per_env} steps: {rate:,.0f} env-steps/s "
          f"(collect {collect:.2f} s, learn {learn:.2f} s per iteration)"
          + (f"   floor {PPO_FLOOR:,}" if device.type == "cuda" and args.ppo_envs == 8192 else ""), flush=True)

    gaps = agreement(warp_config(args.agreement_worlds, args.device, args.overrides), robot)
    print(f"\nagreement with MuJoCo's CPU batch, {args.agreement_worlds} randomised robots, 1 s of random targets:")
    print("  " + "   ".join(f"{field} {gap:.1e}" for field, gap in gaps.items()))
    print(f"\n{time.perf_counter() - started:.0f} s in all")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
