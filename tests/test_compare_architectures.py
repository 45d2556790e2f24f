"""benchmarks/compare_architectures.py: the table and curves from metrics.csv, run bookkeeping, and a tiny
end-to-end comparison that is skipped, not retrained, when run again."""

import importlib.util
import json
import math
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from hiwalk.train.runner import checkpoints, parse_metrics

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "compare_architectures.py"
_spec = importlib.util.spec_from_file_location("compare_architectures", SCRIPT)
compare = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = compare  # dataclasses resolve their module by name
_spec.loader.exec_module(compare)

# 24 steps per env (the preset's) so that some of the untrained robots' episodes end within 2 iterations
TINY = ["algorithm.num_mini_batches=2", "algorithm.num_learning_epochs=1", "runner.logger=csv", "env.num_threads=1"]


def tiny_comparison(out: Path, archs: str, iterations: int, *options: str) -> list[str]:
    """The command line of a comparison small enough for a test: one seed, 8 envs, no compiling."""
    return ["--archs", archs, "--seeds", "0", "--iterations", str(iterations), "--num-envs", "8", "--out", str(out),
            "--eager", *options, *(arg for setting in TINY for arg in ("--set", setting))]


def metrics_csv(rewards: dict[int, float], iterations: int, collect: float = 0.5, learn: float = 0.25,
                **last: float) -> str:
    """A run's metrics.csv: perf rows every iteration, rewards where episodes had finished."""
    rows = ["iteration,tag,value"]
    for it in range(iterations):
        rows += [f"{it},Perf/collection_time,{collect}", f"{it},Perf/learning_time,{learn}",
                 f"{it},Perf/total_fps,{100 * (it + 1)}",
                 # the losses move, so that only the last iteration's value is the final one
                 f"{it},Loss/value,{last.get('value', 1.0) + iterations - it - 1}",
                 f"{it},Loss/surrogate,{last.get('surrogate', -0.1) - (iterations - it - 1)}"]
        if it in rewards:
            rows += [f"{it},Train/mean_reward,{rewards[it]}", f"{it},Train/mean_episode_length,{10 * it}"]
    return "\n".join(rows) + "\n"


def summary(arch: str, seed: int, rewards: dict[int, float], iterations: int = 5, steps: int = 100, **kw):
    return compare.summarize_run(arch, seed, parse_metrics(metrics_csv(rewards, iterations, **kw)), steps)


def test_the_curve_counts_env_steps_and_training_seconds_and_skips_iterations_without_episodes():
    curve = compare.reward_curve(parse_metrics(metrics_csv({1: 0.5, 3: 2.0}, 4)), steps_per_iteration=96)
    assert curve.iterations.tolist() == [1, 3]
    assert curve.env_steps.tolist() == [2 * 96, 4 * 96]
    assert curve.train_s.tolist() == pytest.approx([2 * 0.75, 4 * 0.75])
    assert curve.reward.tolist() == [0.5, 2.0]


def test_a_run_summary_has_the_peak_the_last_values_and_the_mean_timings():
    run = summary("gru", 3, {1: 0.5, 2: 3.0, 4: 1.0}, iterations=5, collect=0.4, learn=0.1, value=0.2,
                  surrogate=-0.03)
    assert run.peak_reward == 3.0
    assert run.final_episode_length == 40
    assert (run.collection_s, run.learning_s) == pytest.approx((0.4, 0.1))
    assert run.fps == pytest.approx(300)
    assert (run.value_loss, run.surrogate_loss) == pytest.approx((0.2, -0.03))


def test_a_run_without_finished_episodes_has_no_peak():
    run = summary("mlp", 0, {}, iterations=2)
    assert run.peak_reward is None and run.curve.reward.size == 0


def test_steps_to_reach_is_the_first_iteration_at_or_over_the_threshold():
    curve = summary("lstm", 0, {0: 1.0, 1: 3.0, 2: 2.0, 3: 4.0}, steps=50).curve
    assert compare.steps_to_reach(curve, 3.0) == 2 * 50
    assert compare.steps_to_reach(curve, 3.5) == 4 * 50
    assert compare.steps_to_reach(curve, 4.1) is None


def test_mean_spread_is_the_mean_and_sample_std_of_the_values_present():
    assert compare.mean_spread([1.0, 2.0, 6.0]) == pytest.approx((3.0, math.sqrt(7.0)))
    assert compare.mean_spread([2.0, None, math.nan, 4.0]) == pytest.approx((3.0, math.sqrt(2.0)))
    assert compare.mean_spread([5.0]) == (5.0, 0.0)
    assert compare.mean_spread([None, math.nan]) is None


def test_the_table_times_each_seed_to_the_mlp_mean_peak():
    runs = [summary("mlp", 0, {0: 1.0, 1: 2.0}), summary("mlp", 1, {0: 3.0, 1: 4.0}),   # mean peak 3
            summary("lstm", 0, {0: 3.5}), summary("lstm", 1, {0: 1.0, 2: 3.0}),
            summary("gru", 0, {0: 0.1}), summary("gru", 1, {0: 0.2})]
    rows = {row["arch"]: row for row in compare.table_rows(runs)}
    assert rows["mlp"]["peak_reward"] == pytest.approx((3.0, math.sqrt(2.0)))
    assert rows["mlp"]["steps_to_reference"] == (100.0, 0.0) and rows["mlp"]["seeds_reaching_reference"] == 1
    assert rows["lstm"]["steps_to_reference"] == pytest.approx((200.0, math.sqrt(2 * 100.0**2)))
    assert rows["lstm"]["seeds_reaching_reference"] == 2
    assert rows["gru"]["steps_to_reference"] is None
    table = compare.format_table(compare.table_rows(runs))
    lines = {line.split(" | ")[0]: line for line in table.splitlines()}
    assert "| Original (MLP)" in lines and "(1/2 seeds)" in lines["| Original (MLP)"]
    assert lines["| GRU"].endswith("| - |") and "(" not in lines["| LSTM"]


def test_without_the_mlp_there_is_no_reference_and_no_steps():
    rows = compare.table_rows([summary("lstm", 0, {0: 1.0})])
    assert rows[0]["steps_to_reference"] is None
    assert compare.format_table(rows).splitlines()[-1].endswith("| - |")


def test_the_mean_curve_averages_the_iterations_every_seed_logged():
    a = summary("lstm", 0, {0: 1.0, 1: 2.0, 2: 3.0}).curve
    b = summary("lstm", 1, {1: 4.0, 2: 5.0}, collect=1.0).curve
    mean = compare.mean_curve([a, b])
    assert mean.iterations.tolist() == [1, 2]
    assert mean.reward.tolist() == [3.0, 4.0]
    assert mean.train_s.tolist() == pytest.approx([(2 * 0.75 + 2 * 1.25) / 2, (3 * 0.75 + 3 * 1.25) / 2])


def test_the_gait_table_lists_every_metric_any_run_reported():
    table = compare.format_eval_table({"lstm": [{"fall_rate": 0.1}, {"fall_rate": 0.3, "new_metric": 2.0}],
                                       "mlp": [{"fall_rate": math.nan}]})
    header, _, lstm, mlp = table.splitlines()
    assert header == "| architecture | fall_rate | new_metric |"
    assert lstm == "| LSTM | 0.2 ± 0.14 | 2 ± 0 |"
    assert mlp == "| Original (MLP) | - | - |"


def plan(archs=("mlp", "cnn1d"), seeds=(0,), layout="paper", iterations=2, extra=TINY):
    return compare.plan_runs(list(archs), list(seeds), "default", layout, 8, iterations, list(extra))


def test_every_run_shares_the_budget_and_the_ablation_drops_the_arm_rewards():
    specs = plan(archs=compare.ARCH_SETTINGS, seeds=(0, 1))
    assert {s.config.observation.layout for s in specs} == {"paper"}
    assert {(s.config.env.num_envs, s.config.runner.max_iterations) for s in specs} == {(8, 2)}
    assert sorted({s.config.runner.seed for s in specs}) == [0, 1]
    by_name = {s.name: s.config for s in specs}
    assert by_name["lstm_no_arm_seed1"].model.arch == "lstm"
    assert not by_name["lstm_no_arm_seed1"].rewards.arm_and_coordination
    assert by_name["lstm_seed1"].rewards.arm_and_coordination
    assert [by_name[f"{a}_seed0"].model.arch for a in ("mlp", "gru", "cnn1d")] == ["mlp", "gru", "cnn1d"]


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"extra": ["env.num_envs=4"]}, "--set env.num_envs=4: the comparison sets env.num_envs itself (use --num-envs)"),
    ({"layout": "lean"}, "cnn1d: model.arch: cnn1d convolves over the frame history"),
    ({"extra": ["env.num_threds=1"]}, "mlp: env.num_threds: unknown setting (did you mean env.num_threads?)"),
])
def test_a_plan_that_cannot_run_is_refused_before_training(kwargs, message):
    with pytest.raises(compare.UsageError, match="^" + re.escape(message)):
        plan(**kwargs)


def test_a_run_folder_from_another_setup_or_a_longer_budget_is_refused(tmp_path):
    from hiwalk.train.runner import save_config

    spec = plan(archs=("mlp",))[0]
    run_dir = tmp_path / spec.name
    assert compare.run_state(run_dir, spec) == "new"
    save_config(spec.config, run_dir)
    (run_dir / "model_0.pt").touch()
    assert compare.run_state(run_dir, spec) == "partial"
    (run_dir / "model_1.pt").touch()
    assert compare.run_state(run_dir, spec) == "partial"  # no latest.onnx: the last checkpoint's export broke
    (run_dir / "latest.onnx").touch()
    assert compare.run_state(run_dir, spec) == "done"
    with pytest.raises(compare.UsageError, match=r"holds 2 iterations, more than --iterations 1"):
        compare.run_state(run_dir, plan(archs=("mlp",), iterations=1)[0])
    other = compare.plan_runs(["mlp"], [0], "default", "paper", 16, 2, TINY)[0]
    with pytest.raises(compare.UsageError, match=r"trained with env\.num_envs=8, this comparison asks for 16"):
        compare.run_state(run_dir, other)


def test_gait_metrics_are_evaluated_once_per_run(tmp_path):
    spec = plan(archs=("mlp",))[0]
    calls = []

    def evaluator(policy: Path, episodes: int) -> dict[str, float]:
        calls.append((policy, episodes))
        return {"fall_rate": 0.25}

    for _ in range(2):
        assert compare.evaluate_run(tmp_path / "run", spec, 3, tmp_path / "eval", evaluator) == {"fall_rate": 0.25}
    assert calls == [(tmp_path / "run" / "latest.onnx", 3)]
    compare.evaluate_run(tmp_path / "run", spec, 5, tmp_path / "eval", evaluator)
    assert len(calls) == 2


@pytest.mark.parametrize(("args", "message"), [
    (["--archs", "mlp,transformer"], "argument --archs: expected a comma-separated list of mlp, gru"),
    (["--seeds", "0,-1"], "argument --seeds: expected comma-separated integers >= 0"),
    (["--iterations", "0"], "argument --iterations: expected an integer >= 1, got '0'"),
    (["--set", "runner.seed=3"], "--set runner.seed=3: the comparison sets runner.seed itself (use --seeds)"),
])
def test_bad_options_end_with_one_line_and_exit_code_2(tmp_path, capsys, args, message):
    with pytest.raises(SystemExit) as caught:
        compare.main(["--out", str(tmp_path), *args])
    assert caught.value.code == 2
    error = capsys.readouterr().err.strip().splitlines()[-1]
    assert error.startswith("compare_architectures: error: ") and message in error
    assert not (tmp_path / "runs").exists()


def test_a_tiny_comparison_writes_the_table_and_curves_and_skips_finished_runs_when_run_again(tmp_path, capsys):
    out = tmp_path / "compare"
    argv = tiny_comparison(out, "mlp,cnn1d", 2, "--torch-threads", "1")
    assert compare.main(argv) == 0
    printed = capsys.readouterr().out
    assert "[mlp_seed0] it 2/2" in printed and "[cnn1d_seed0] it 2/2" in printed
    for name in ("mlp_seed0", "cnn1d_seed0"):
        assert [it for it, _ in checkpoints(out / "runs" / name)] == [0, 1]
    table = (out / "table.md").read_text()
    assert "| Original (MLP) |" in table and "| CNN1D |" in table and table in printed
    assert "| Original (MLP) | - |" not in table  # episodes ended: a peak reward
    assert (out / "reward_curves.png").stat().st_size > 10_000
    stamps = {p: p.stat().st_mtime_ns for p in (out / "runs").rglob("model_*.pt")}

    assert compare.main(argv) == 0
    printed = capsys.readouterr().out
    assert "mlp_seed0: finished before, skipped" in printed and "cnn1d_seed0: finished before, skipped" in printed
    assert "it 1/2" not in printed
    assert {p: p.stat().st_mtime_ns for p in (out / "runs").rglob("model_*.pt")} == stamps
    assert (out / "table.md").read_text() == table

    results = json.loads((out / "results.json").read_text())
    assert [run["arch"] for run in results["runs"]] == ["mlp", "cnn1d"]
    assert np.isclose(results["runs"][0]["curve"]["env_steps"][-1], 2 * 8 * 24)


def test_parallel_runs_get_a_share_of_the_cores_and_may_resume_on_other_thread_counts(tmp_path):
    from hiwalk.train.runner import save_config

    shared = compare.plan_runs(["mlp"], [0], "default", "paper", 8, 2, TINY[:-1], physics_threads=1)[0]
    assert shared.config.env.num_threads == 1
    chosen = compare.plan_runs(["mlp"], [0], "default", "paper", 8, 2, [*TINY[:-1], "env.num_threads=2"],
                               physics_threads=1)[0]
    assert chosen.config.env.num_threads == 2  # the user's --set wins
    run_dir = tmp_path / shared.name
    save_config(shared.config, run_dir)
    (run_dir / "model_0.pt").touch()
    assert compare.run_state(run_dir, chosen) == "partial"  # threads change the speed, not what is learned


def test_parallel_runs_train_at_the_same_time(tmp_path, capsys):
    out = tmp_path / "compare"
    argv = tiny_comparison(out, "mlp,gru", 1, "--parallel", "2")
    assert compare.main(argv) == 0
    printed = capsys.readouterr().out
    lines = printed.splitlines()
    started = [i for i, line in enumerate(lines) if re.match(r"\[\d/2\] \w+: training", line)]
    finished = [i for i, line in enumerate(lines) if re.match(r"\[\d/2\] \w+: done in", line)]
    assert len(started) == 2 and len(finished) == 2
    assert max(started) < min(finished)  # the second run started before the first one ended
    table = (out / "table.md").read_text()
    assert "| Original (MLP) |" in table and "| GRU |" in table
