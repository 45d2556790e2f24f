"""The paper's Table III: MLP ("Original"), GRU, CNN1D and LSTM actors trained on one budget, plus an ablation.

    .venv/bin/python benchmarks/compare_architectures.py --iterations 300 --num-envs 512 --seeds 0,1
    .venv/bin/python benchmarks/compare_architectures.py ... --eval-episodes 20     # gait metrics too
    .venv/bin/python benchmarks/compare_architectures.py ... --parallel 2           # two runs at a time

Every (arch, seed) trains as a `hiwalk-train` subprocess into DIR/runs/<arch>_seed<seed>, on the same preset,
observation layout (default `paper`: 15 frames, which CNN1D needs), environment count, iterations and seeds.
`lstm_no_arm` is the LSTM without the arm and coordination rewards (Eq. 1-9, `rewards.arm_and_coordination`).
Run it again and finished runs are skipped, interrupted ones resumed from their last checkpoint. `--parallel N`
trains N runs at a time, each on cores/N physics and torch threads: on 2 cores two runs together made 1.7x the env
steps per second of one run alone (2,858 against 1,650, 2026-12-16), because one run leaves the cores idle while
its learner and its physics take turns. FPS and timings then describe runs that shared the machine alike. Writes
    DIR/table.md            per architecture, mean ± sample std over seeds (and gait metrics with --eval-episodes)
    DIR/results.json        the same numbers, each run's summary and reward curve
    DIR/reward_curves.png   mean reward against env steps and against training seconds
"""

from __future__ import annotations

import argparse
import concurrent.futures
import dataclasses
import json
import math
import os
import signal
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from types import FrameType
from typing import Any

import numpy as np

from hiwalk.robot import load_robot
from hiwalk.train.cli import LOG_FILE
from hiwalk.train.config import ConfigError, TrainConfig, apply_overrides, parse_override, preset
from hiwalk.train.models import ModelSetupError
from hiwalk.train.names import PRESETS
from hiwalk.train.runner import (
    COLLECTION_TIME,
    CONFIG_FILE,
    LEARNING_TIME,
    POLICY_FILE,
    Metrics,
    build_train_cfg,
    checkpoints,
    load_config,
    read_metrics,
    training_seconds,
)

REWARD = "Train/mean_reward"
EPISODE_LENGTH = "Train/mean_episode_length"
FPS = "Perf/total_fps"
VALUE_LOSS = "Loss/value"
SURROGATE_LOSS = "Loss/surrogate"

# Table III compares the families as the paper has them: the recurrent ones unmirrored, like the others.
ARCH_SETTINGS: dict[str, tuple[str, ...]] = {
    "mlp": ("model.arch=mlp",),
    "gru": ("model.arch=gru", "model.mirror=false"),
    "cnn1d": ("model.arch=cnn1d",),
    "lstm": ("model.arch=lstm", "model.mirror=false"),
    "lstm_no_arm": ("model.arch=lstm", "model.mirror=false", "rewards.arm_and_coordination=false"),
}
LABELS = {"mlp": "Original (MLP)", "gru": "GRU", "cnn1d": "CNN1D", "lstm": "LSTM",
          "lstm_no_arm": "LSTM, no arm/coordination rewards"}
# what makes the comparison fair is set by its own options, never by --set
OWN_SETTINGS = {"observation.layout": "--layout", "env.num_envs": "--num-envs", "runner.seed": "--seeds",
                "runner.max_iterations": "--iterations", "model.arch": "--archs",
                "rewards.arm_and_coordination": "--archs ...,lstm_no_arm",
                "model.mirror": "--archs; each family is compared unmirrored, as Table III has it"}
REFERENCE_ARCH = "mlp"  # the other architectures are timed to this one's peak reward
# settings a run may be resumed with changed: how long and on how many threads, not what it learns
RUNTIME_SETTINGS = ("runner.max_iterations", "env.num_threads")


class UsageError(ValueError):
    """A bad option or a run directory that does not fit the comparison; the message is one line."""


# ------------------------------------------------------------------ metrics of one run

@dataclasses.dataclass(frozen=True)
class Curve:
    """Mean reward over the iterations that logged one, with the env steps and training seconds spent by then."""

    iterations: np.ndarray
    env_steps: np.ndarray
    train_s: np.ndarray
    reward: np.ndarray


def reward_curve(metrics: Metrics, steps_per_iteration: int) -> Curve:
    """Training seconds as `training_seconds` counts them, so runs compare by the work they did."""
    spent = training_seconds(metrics)
    rewarded = [it for it in sorted(metrics.get(REWARD, {})) if it in spent]
    iterations = np.array(rewarded, dtype=int)
    return Curve(iterations=iterations, env_steps=(iterations + 1) * steps_per_iteration,
                 train_s=np.array([spent[it] for it in rewarded], dtype=float),
                 reward=np.array([metrics[REWARD][it] for it in rewarded], dtype=float))


def steps_to_reach(curve: Curve, threshold: float) -> int | None:
    """Env steps at the end of the first iteration whose mean reward reaches `threshold`; None if none does."""
    hits = np.flatnonzero(curve.reward >= threshold)
    return int(curve.env_steps[hits[0]]) if hits.size else None


def _last(metrics: Metrics, tag: str) -> float | None:
    values = metrics.get(tag)
    return values[max(values)] if values else None


def _mean(metrics: Metrics, tag: str) -> float | None:
    values = metrics.get(tag)
    return statistics.fmean(values.values()) if values else None


@dataclasses.dataclass(frozen=True)
class RunSummary:
    arch: str
    seed: int
    peak_reward: float | None
    final_episode_length: float | None    # policy steps
    fps: float | None                     # env steps per second of training
    collection_s: float | None            # per iteration
    learning_s: float | None              # per iteration
    value_loss: float | None              # of the last iteration
    surrogate_loss: float | None
    curve: Curve


def summarize_run(arch: str, seed: int, metrics: Metrics, steps_per_iteration: int) -> RunSummary:
    curve = reward_curve(metrics, steps_per_iteration)
    return RunSummary(
        arch=arch, seed=seed, peak_reward=float(curve.reward.max()) if curve.reward.size else None,
        final_episode_length=_last(metrics, EPISODE_LENGTH), fps=_mean(metrics, FPS),
        collection_s=_mean(metrics, COLLECTION_TIME), learning_s=_mean(metrics, LEARNING_TIME),
        value_loss=_last(metrics, VALUE_LOSS), surrogate_loss=_last(metrics, SURROGATE_LOSS), curve=curve)


# ------------------------------------------------------------------ the table over seeds

def mean_spread(values: Iterable[float | None]) -> tuple[float, float] | None:
    """(mean, sample standard deviation) of the values present and finite; spread 0 for one, None for none.

    NaN is the evaluation's "not measurable" and None a metric a run never logged: neither is a number to average.
    """
    present = [v for v in values if v is not None and math.isfinite(v)]
    if not present:
        return None
    return statistics.fmean(present), statistics.stdev(present) if len(present) > 1 else 0.0


COLUMNS: tuple[tuple[str, str], ...] = (
    ("peak_reward", "peak mean reward"),
    ("final_episode_length", "final episode length (steps)"),
    ("fps", "FPS (env steps/s)"),
    ("collection_s", "collection (s/it)"),
    ("learning_s", "learning (s/it)"),
    ("value_loss", "final value loss"),
    ("surrogate_loss", "final surrogate loss"),
)


def table_rows(summaries: Sequence[RunSummary], reference: str = REFERENCE_ARCH) -> list[dict[str, Any]]:
    """One row per architecture (in first-seen order): mean and spread of each column over its seeds, and
    the env steps each seed needed to reach the reference architecture's peak reward (its mean over seeds)."""
    archs = list(dict.fromkeys(s.arch for s in summaries))
    reference_peak = mean_spread(s.peak_reward for s in summaries if s.arch == reference)
    rows = []
    for arch in archs:
        runs = [s for s in summaries if s.arch == arch]
        row: dict[str, Any] = {"arch": arch, "seeds": [s.seed for s in runs]}
        for key, _ in COLUMNS:
            row[key] = mean_spread(getattr(s, key) for s in runs)
        if reference_peak is None:
            row["steps_to_reference"] = None
        else:
            reached = [steps_to_reach(s.curve, reference_peak[0]) for s in runs]
            row["steps_to_reference"] = mean_spread(reached)
            row["seeds_reaching_reference"] = sum(r is not None for r in reached)
        rows.append(row)
    return rows


def _pm(stat: tuple[float, float] | None, integer: bool = False) -> str:
    if stat is None:
        return "-"
    mean, spread = stat
    return f"{mean:,.0f} ± {spread:,.0f}" if integer else f"{mean:.4g} ± {spread:.2g}"


def format_table(rows: Sequence[dict[str, Any]], reference: str = REFERENCE_ARCH) -> str:
    header = ["architecture", *(title for _, title in COLUMNS), f"env steps to {LABELS[reference]} peak"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in rows:
        steps = _pm(row["steps_to_reference"], integer=True)
        if row["steps_to_reference"] is not None and row["seeds_reaching_reference"] < len(row["seeds"]):
            steps += f" ({row['seeds_reaching_reference']}/{len(row['seeds'])} seeds)"
        cells = [LABELS[row["arch"]], *(_pm(row[key], integer=key == "fps") for key, _ in COLUMNS), steps]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def format_eval_table(evaluations: dict[str, list[dict[str, float]]]) -> str:
    """Gait metrics per architecture, mean ± spread over seeds, whatever keys the evaluation reported."""
    keys = list(dict.fromkeys(key for runs in evaluations.values() for run in runs for key in run))
    lines = ["| architecture | " + " | ".join(keys) + " |", "|" + "---|" * (len(keys) + 1)]
    for arch, runs in evaluations.items():
        cells = [_pm(mean_spread(run.get(key) for run in runs)) for key in keys]
        lines.append(f"| {LABELS[arch]} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot_curves(summaries: Sequence[RunSummary], path: Path) -> None:
    """Mean reward against env steps and against training seconds: each seed thin, their mean thick."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    figure, (by_steps, by_time) = plt.subplots(1, 2, figsize=(13, 4.5), sharey=True)
    archs = list(dict.fromkeys(s.arch for s in summaries))
    for index, arch in enumerate(archs):
        color = f"C{index}"
        curves = [s.curve for s in summaries if s.arch == arch and s.curve.reward.size]
        for curve in curves:
            by_steps.plot(curve.env_steps, curve.reward, color=color, alpha=0.3, linewidth=0.8)
            by_time.plot(curve.train_s, curve.reward, color=color, alpha=0.3, linewidth=0.8)
        if curves:
            mean = mean_curve(curves)
            style = {"color": color, "linewidth": 2, "label": LABELS[arch],
                     "marker": "o" if mean.reward.size < 30 else None}  # short runs: points, not a line
            by_steps.plot(mean.env_steps, mean.reward, **style)
            by_time.plot(mean.train_s, mean.reward, **style)
    by_steps.set(xlabel="env steps", ylabel="mean reward (last 100 episodes)")
    by_time.set(xlabel="training time (s, collection + learning)")
    for axes in (by_steps, by_time):
        axes.grid(alpha=0.3)
    if by_steps.get_legend_handles_labels()[0]:  # runs so short that no episode ended draw nothing
        by_steps.legend()
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


def mean_curve(curves: Sequence[Curve]) -> Curve:
    """The seeds' mean at the iterations every seed logged a reward for."""
    common = sorted(set.intersection(*(set(c.iterations.tolist()) for c in curves)))

    def at_common(curve: Curve, values: np.ndarray) -> np.ndarray:
        return values[np.searchsorted(curve.iterations, common)]

    return Curve(iterations=np.array(common, dtype=int),
                 env_steps=np.mean([at_common(c, c.env_steps) for c in curves], axis=0),
                 train_s=np.mean([at_common(c, c.train_s) for c in curves], axis=0),
                 reward=np.mean([at_common(c, c.reward) for c in curves], axis=0))


# ------------------------------------------------------------------ the runs

@dataclasses.dataclass(frozen=True)
class RunSpec:
    arch: str
    seed: int
    config: TrainConfig
    overrides: tuple[str, ...]

    @property
    def name(self) -> str:
        return f"{self.arch}_seed{self.seed}"


def plan_runs(archs: Sequence[str], seeds: Sequence[int], preset_name: str, layout: str, num_envs: int,
              iterations: int, extra: Sequence[str], physics_threads: int | None = None) -> list[RunSpec]:
    """Every (arch, seed) with the shared budget; each config is built and checked before any run starts.
    `physics_threads` sets env.num_threads unless `extra` does."""
    for text in extra:
        key = parse_override(text)[0]
        if key in OWN_SETTINGS:
            raise UsageError(f"--set {text}: the comparison sets {key} itself (use {OWN_SETTINGS[key]})")
    if physics_threads is not None and not any(parse_override(t)[0] == "env.num_threads" for t in extra):
        extra = (*extra, f"env.num_threads={physics_threads}")
    robot = load_robot()
    specs = []
    for arch in archs:
        for seed in seeds:
            overrides = (*extra, f"observation.layout={layout}", f"env.num_envs={num_envs}",
                         f"runner.seed={seed}", f"runner.max_iterations={iterations}", *ARCH_SETTINGS[arch])
            try:
                config = apply_overrides(preset(preset_name), list(overrides))
                build_train_cfg(config, robot)
            except (ConfigError, ModelSetupError) as exc:
                raise UsageError(f"{arch}: {exc}") from None
            specs.append(RunSpec(arch, seed, config, overrides))
    return specs


def _flat(data: Any, prefix: str = "") -> dict[str, Any]:
    """Nested config dicts as {"section.field": value}."""
    if not isinstance(data, dict):
        return {prefix: data}
    return {k: v for key, value in data.items() for k, v in _flat(value, f"{prefix}.{key}" if prefix else key).items()}


def run_state(run_dir: Path, spec: RunSpec) -> str:
    """"new", "partial" (resume it) or "done"; a run trained with other settings is refused, not mixed in."""
    found = checkpoints(run_dir) if run_dir.is_dir() else []
    if not found or not (run_dir / CONFIG_FILE).is_file():
        return "new"
    trained, wanted = _flat(load_config(run_dir).to_dict()), _flat(spec.config.to_dict())
    differ = [key for key in wanted if key not in RUNTIME_SETTINGS and trained.get(key) != wanted[key]]
    if differ:
        key = differ[0]
        raise UsageError(f"{run_dir / CONFIG_FILE}: trained with {key}={trained.get(key)!r}, this "
                         f"comparison asks for {wanted[key]!r}; pick another --out")
    iterations = spec.config.runner.max_iterations
    trained_iterations = found[-1][0] + 1
    if trained_iterations > iterations:
        raise UsageError(f"{run_dir}: holds {trained_iterations} iterations, more than --iterations {iterations}; "
                         "pick another --out")
    done = trained_iterations == iterations and (run_dir / POLICY_FILE).is_file()
    return "done" if done else "partial"


def train_command(spec: RunSpec, runs_dir: Path, state: str, preset_name: str, torch_threads: int,
                  eager: bool = False) -> list[str]:
    common = [sys.executable, "-m", "hiwalk.train.cli", "--runs-dir", str(runs_dir), "--run-name", spec.name,
              "--torch-threads", str(torch_threads), *(["--eager"] if eager else [])]
    if state == "partial":
        return [*common, "--resume", "--max-iterations", str(spec.config.runner.max_iterations)]
    return [*common, "--preset", preset_name, *(arg for o in spec.overrides for arg in ("--set", o))]


def train_run(command: list[str], run_dir: Path, running: set[subprocess.Popen] | None = None) -> int:
    """Run hiwalk-train with its whole output in the run's train.log and its progress lines on stdout.

    The trainer has its own session, so that Ctrl-C or a kill reaches it once, from the caller, as the SIGTERM
    on which it saves its last finished iteration: the process is in `running` while it runs, for the caller
    to terminate; its remaining output is still logged.
    """
    run_dir.mkdir(parents=True, exist_ok=True)
    progress = f"[{run_dir.name}]"
    with (run_dir / LOG_FILE).open("a", buffering=1) as log, subprocess.Popen(
            command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, text=True,
            bufsize=1, start_new_session=True) as process:
        if running is not None:
            running.add(process)
        try:
            assert process.stdout is not None
            for line in process.stdout:
                log.write(line)
                if line.startswith(progress) or line.startswith("hiwalk-train: error"):
                    print(line, end="", flush=True)
        finally:
            if running is not None:
                running.discard(process)
    return process.returncode


def read_run(run_dir: Path, spec: RunSpec) -> RunSummary:
    cfg = spec.config
    metrics = read_metrics(run_dir)
    return summarize_run(spec.arch, spec.seed, metrics, cfg.env.num_envs * cfg.runner.num_steps_per_env)


Evaluator = Callable[[Path, int], dict[str, float]]


def load_evaluator() -> Evaluator:
    """hiwalk.eval.trials, imported only when gait metrics are asked for."""
    try:
        from hiwalk.eval.trials import EvalConfig, evaluate
    except ImportError as exc:
        raise UsageError(f"--eval-episodes: the evaluation suite is not available ({exc}); use --eval-episodes 0"
                         ) from None

    def evaluate_policy(policy: Path, episodes: int) -> dict[str, float]:
        return {key: float(value) for key, value in evaluate(policy, EvalConfig(episodes=episodes)).metrics.items()}

    return evaluate_policy


def evaluate_run(run_dir: Path, spec: RunSpec, episodes: int, cache_dir: Path,
                 evaluator: Evaluator) -> dict[str, float]:
    """The final policy's gait metrics, cached per run so a re-run does not evaluate again."""
    cache = cache_dir / f"{spec.name}.json"
    key = {"episodes": episodes, "iterations": spec.config.runner.max_iterations}
    if cache.is_file():
        cached = json.loads(cache.read_text())
        if cached.get("key") == key:
            return cached["metrics"]
    metrics = evaluator(run_dir / POLICY_FILE, episodes)
    cache_dir.mkdir(parents=True, exist_ok=True)
    cache.write_text(json.dumps({"key": key, "metrics": metrics}, indent=1))
    return metrics


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    return value


# ------------------------------------------------------------------ command line

def _names(text: str) -> list[str]:
    archs = [a.strip() for a in text.split(",") if a.strip()]
    unknown = [a for a in archs if a not in ARCH_SETTINGS]
    if unknown or not archs:
        raise argparse.ArgumentTypeError(f"expected a comma-separated list of {', '.join(ARCH_SETTINGS)}, "
                                         f"got {text!r}")
    return list(dict.fromkeys(archs))


def _seeds(text: str) -> list[int]:
    try:
        seeds = [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        seeds = []
    if not seeds or min(seeds) < 0:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers >= 0, e.g. 0,1, got {text!r}")
    return list(dict.fromkeys(seeds))


def _at_least(lo: int) -> Callable[[str], int]:
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = lo - 1
        if value < lo:
            raise argparse.ArgumentTypeError(f"expected an integer >= {lo}, got {text!r}")
        return value
    return parse


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="compare_architectures", description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=_at_least(1), default=300, help="PPO iterations per run (300)")
    parser.add_argument("--num-envs", type=_at_least(1), default=512, help="environments per run (512)")
    parser.add_argument("--seeds", type=_seeds, default=[0, 1], help="runner.seed values (0,1)")
    parser.add_argument("--archs", type=_names, default=list(ARCH_SETTINGS),
                        help=f"architectures ({','.join(ARCH_SETTINGS)})")
    parser.add_argument("--layout", choices=("paper", "lean"), default="paper",
                        help="observation layout of every run (paper: the 15-frame history CNN1D needs)")
    parser.add_argument("--preset", choices=PRESETS, default="default",
                        help="hyperparameters (default: the CPU preset; paper: Table II)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="a config value for every run, as hiwalk-train --set (repeatable)")
    parser.add_argument("--out", type=Path, default=Path("runs/compare"), help="output directory (runs/compare)")
    parser.add_argument("--eval-episodes", type=_at_least(0), default=0,
                        help="episodes of gait evaluation per final policy (0: skip)")
    parser.add_argument("--torch-threads", type=_at_least(0), default=0,
                        help="hiwalk-train --torch-threads (0: hiwalk-train's default; with --parallel N: cores/N)")
    parser.add_argument("--parallel", type=_at_least(1), default=1,
                        help="runs trained at a time, each on cores/N physics threads (default 1)")
    parser.add_argument("--eager", action="store_true", help="hiwalk-train --eager: no torch.compile of the env")
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    runs_dir = args.out / "runs"
    cores = len(os.sched_getaffinity(0))
    share = max(1, cores // args.parallel) if args.parallel > 1 else None  # threads per run, when runs share
    try:
        specs = plan_runs(args.archs, args.seeds, args.preset, args.layout, args.num_envs, args.iterations,
                          args.overrides, physics_threads=share)
        states = {spec.name: run_state(runs_dir / spec.name, spec) for spec in specs}
        evaluator = load_evaluator() if args.eval_episodes else None
    except (UsageError, ConfigError) as exc:
        parser.exit(2, f"compare_architectures: error: {exc}\n")
    torch_threads = args.torch_threads or share or 0

    failed: list[str] = []
    running: set[subprocess.Popen] = set()

    def train_one(number: int, spec: RunSpec) -> None:
        state = states[spec.name]
        print(f"[{number}/{len(specs)}] {spec.name}: {'resuming' if state == 'partial' else 'training'}",
              flush=True)
        start = time.monotonic()
        command = train_command(spec, runs_dir, state, args.preset, torch_threads, args.eager)
        code = train_run(command, runs_dir / spec.name, running)
        if code != 0:
            failed.append(f"{spec.name} (hiwalk-train exit code {code}, see {runs_dir / spec.name / LOG_FILE})")
        print(f"[{number}/{len(specs)}] {spec.name}: {'failed' if code else 'done'} in "
              f"{time.monotonic() - start:.1f} s", flush=True)

    for number, spec in enumerate(specs, 1):
        if states[spec.name] == "done":
            print(f"[{number}/{len(specs)}] {spec.name}: finished before, skipped", flush=True)
    todo = [(number, spec) for number, spec in enumerate(specs, 1) if states[spec.name] != "done"]
    with concurrent.futures.ThreadPoolExecutor(max_workers=args.parallel) as pool:
        futures = [pool.submit(train_one, number, spec) for number, spec in todo]
        try:
            for future in concurrent.futures.as_completed(futures):
                future.result()
        except KeyboardInterrupt:
            for future in futures:
                future.cancel()
            signalled: set[subprocess.Popen] = set()
            while not all(future.done() for future in futures):  # a run may be starting just now
                for process in running - signalled:  # once: a second SIGTERM would cut its checkpoint short
                    process.terminate()
                    signalled.add(process)
                concurrent.futures.wait(futures, timeout=0.5)
            print("interrupted: the runs in progress saved their last finished iteration; the same command goes "
                  "on from there", flush=True)
            return 130

    finished = [s for s in specs if run_state(runs_dir / s.name, s) == "done"]
    summaries = [read_run(runs_dir / s.name, s) for s in finished]
    evaluations: dict[str, list[dict[str, float]]] = {}
    for spec in finished if evaluator else []:
        try:
            metrics = evaluate_run(runs_dir / spec.name, spec, args.eval_episodes, args.out / "eval", evaluator)
        except Exception as exc:  # an evaluation that breaks must not cost the table of hours of training
            failed.append(f"{spec.name} evaluation ({type(exc).__name__}: {exc})")
            continue
        evaluations.setdefault(spec.arch, []).append(metrics)
        print(f"{spec.name}: " + ", ".join(f"{k} {v:.4g}" for k, v in metrics.items()), flush=True)

    table = write_outputs(args, summaries, evaluations)
    print(table)
    if failed:
        print("not in the table: " + "; ".join(failed), file=sys.stderr)
        return 1
    return 0


def _interrupt(signum: int, frame: FrameType | None) -> None:
    raise KeyboardInterrupt


def write_outputs(args: argparse.Namespace, summaries: Sequence[RunSummary],
                  evaluations: dict[str, list[dict[str, float]]]) -> str:
    args.out.mkdir(parents=True, exist_ok=True)
    rows = table_rows(summaries)
    setup = (f"{args.preset} preset, {args.layout} layout, {args.num_envs} envs, {args.iterations} iterations, "
             f"seeds {','.join(map(str, args.seeds))}")
    table = (f"# Architectures ({setup})\n\nMean ± sample standard deviation over seeds.\n\n"
             + format_table(rows))
    if "lstm_no_arm" in {row["arch"] for row in rows}:
        table += ("\nThe ablation's reward has no arm and coordination terms, so its reward column (and its steps "
                  "to the MLP's peak) measure a different sum.\n")
    if evaluations:
        table += f"\n## Gait metrics of the final policies ({args.eval_episodes} episodes each)\n\n"
        table += format_eval_table(evaluations)
    (args.out / "table.md").write_text(table)
    results = {"setup": {"preset": args.preset, "layout": args.layout, "num_envs": args.num_envs,
                         "iterations": args.iterations, "seeds": args.seeds, "overrides": args.overrides},
               "table": rows, "runs": [dataclasses.asdict(s) for s in summaries], "evaluation": evaluations}
    (args.out / "results.json").write_text(json.dumps(_jsonable(results), indent=1))
    if summaries:
        plot_curves(summaries, args.out / "reward_curves.png")
    return table


if __name__ == "__main__":
    signal.signal(signal.SIGTERM, _interrupt)  # `kill` stops like Ctrl-C: the current run saves first
    sys.exit(main())
