"""benchmarks/time_to_floors.py: which checkpoints are scored, the cache of scores, the table and the first pass."""

import importlib.util
import math
import os
import sys
from pathlib import Path

import pytest

from hiwalk.train import cli
from hiwalk.train.config import ConfigError

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "time_to_floors.py"
_spec = importlib.util.spec_from_file_location("time_to_floors", SCRIPT)
floors = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = floors
_spec.loader.exec_module(floors)

PASSING = {"fall_rate": 0.0, "vx_tracking_error": 0.03, "yaw_rate_tracking_error": 0.1, "push_survival": 1.0,
           "arm_leg_correlation_left": 0.9, "arm_leg_correlation_right": 0.9, "swing_amplitude_deg_left": 30.0,
           "swing_amplitude_deg_right": 30.0, "gait_symmetry_index": 8.0, "grid_vx_error": 0.02,
           "grid_vy_error": 0.03, "grid_yaw_rate_error": 0.05, "stop_s": 0.4, "stand_double_support": 0.98,
           "stand_drift_speed": 0.01, "stand_arm_swing_deg": 2.0, "start_s": 0.5}


def fake_run(folder: Path, iterations: list[int], seconds_per_iteration: float = 6.0) -> Path:
    """A run folder with empty checkpoints and a metrics.csv timing every iteration."""
    folder.mkdir()
    for it in iterations:
        (folder / f"model_{it}.pt").write_bytes(b"")
    rows = ["iteration,tag,value"]
    for it in range(max(iterations) + 1):
        rows += [f"{it},Perf/collection_time,{seconds_per_iteration / 2}",
                 f"{it},Perf/learning_time,{seconds_per_iteration / 2}"]
    (folder / "metrics.csv").write_text("\n".join(rows) + "\n")
    return folder


class Scorer:
    """Turns at `turns_at`: before it the yaw error fails its floor."""

    def __init__(self, turns_at: int) -> None:
        self.turns_at, self.scored = turns_at, []

    def __call__(self, iteration: int, checkpoint: Path) -> dict[str, float]:
        self.scored.append(iteration)
        return {**PASSING, "yaw_rate_tracking_error": 0.1 if iteration >= self.turns_at else 0.3}


def test_every_nth_checkpoint_from_the_start_and_the_newest_are_chosen():
    assert floors.choose([0, 50, 100, 150, 200, 230], every=100, start=1, listed=None) == [100, 200, 230]
    assert floors.choose([0, 50, 100, 150], every=50, start=100, listed=None) == [100, 150]
    assert floors.choose([0, 50, 100], every=100, start=500, listed=None) == []


def test_listed_checkpoints_must_exist():
    assert floors.choose([50, 100, 150], every=100, start=1, listed=[150, 50]) == [50, 150]
    expected = r"--checkpoints: no model_120.pt in the run \(latest: model_50.pt, model_100.pt, model_150.pt\)"
    with pytest.raises(ConfigError, match=expected):
        floors.choose([50, 100, 150], every=100, start=1, listed=[100, 120])


def test_a_missing_metric_fails_its_floor_and_a_left_right_pair_is_named_once():
    assert floors.failed_floors(PASSING) == []
    assert floors.failed_floors({**PASSING, "push_survival": math.nan}) == ["push"]
    assert floors.failed_floors({**PASSING, "swing_amplitude_deg_left": 40.0, "swing_amplitude_deg_right": 5.0,
                                 "fall_rate": 0.05}) == ["falls", "swing"]


def test_the_first_passing_checkpoint_and_its_training_time_are_reported(tmp_path):
    run_dir = fake_run(tmp_path / "run", [100, 200, 300, 400])
    lines: list[str] = []
    scores = floors.Scores(run_dir / "floors", {"episodes": 100})
    first = floors.run(run_dir, [100, 200, 300, 400], scores, Scorer(turns_at=300), False, lines.append)
    assert first == 300
    table = lines[0].splitlines()
    assert table[2].startswith("| 100 | 10 min | 0% | 0.030 | 0.300 | 100% | 0.90 / 0.90 | 30.0 / 30.0 | 8.0 | "
                               "0.020 / 0.030 / 0.050 | 0.4 / 0.5 | 98% | yaw |")
    assert table[4].endswith("| none |")
    assert lines[1] == "first to pass every floor: iteration 300, 30.1 min of training"


def test_scores_are_kept_per_settings_and_only_new_or_rewritten_checkpoints_are_scored_again(tmp_path):
    run_dir = fake_run(tmp_path / "run", [100, 200, 300])
    settings = {"episodes": 100}
    first = Scorer(turns_at=300)
    floors.run(run_dir, [100, 200], floors.Scores(run_dir / "floors", settings), first, False, lambda _: None)
    again = Scorer(turns_at=300)
    checkpoint = run_dir / "model_200.pt"
    os.utime(checkpoint, ns=(checkpoint.stat().st_atime_ns, checkpoint.stat().st_mtime_ns + 10**9))
    floors.run(run_dir, [100, 200, 300], floors.Scores(run_dir / "floors", settings), again, False, lambda _: None)
    assert (first.scored, again.scored) == ([100, 200], [200, 300])
    other_settings = Scorer(turns_at=300)
    floors.run(run_dir, [100], floors.Scores(run_dir / "floors", {"episodes": 10}), other_settings, False,
               lambda _: None)
    assert other_settings.scored == [100]
    first_settings_again = Scorer(turns_at=300)  # the scores made with the first settings are still there
    floors.run(run_dir, [100, 200, 300], floors.Scores(run_dir / "floors", settings), first_settings_again, False,
               lambda _: None)
    assert first_settings_again.scored == []


def test_stop_at_pass_scores_nothing_after_the_first_pass(tmp_path):
    run_dir = fake_run(tmp_path / "run", [100, 200, 300])
    scorer, lines = Scorer(turns_at=200), []
    floors.run(run_dir, [100, 200, 300], floors.Scores(run_dir / "floors", {}), scorer, True, lines.append)
    assert scorer.scored == [100, 200]
    assert lines[-1].startswith("first to pass every floor: iteration 200")


def test_a_real_checkpoint_is_exported_and_evaluated(tmp_path, capsys, null_training_env):
    tiny = ["env.num_envs=4", "runner.num_steps_per_env=8", "runner.max_iterations=2", "runner.save_interval=1",
            "algorithm.num_mini_batches=2", "algorithm.num_learning_epochs=1", "runner.logger=csv"]
    assert cli.main(["--runs-dir", str(tmp_path), "--run-name", "walk",
                     *(arg for setting in tiny for arg in ("--set", setting))]) == 0
    capsys.readouterr()
    assert floors.main([str(tmp_path / "walk"), "--checkpoints", "1", "--episodes", "2"]) == 0
    out = capsys.readouterr().out
    assert "| 1 | 0 min |" in out and out.rstrip().endswith("(latest scored: 1)")
    assert (tmp_path / "walk" / "floors" / "model_1.onnx").is_file()


def test_a_folder_that_is_not_a_run_is_refused_in_one_line(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_:
        floors.main([str(tmp_path), "--checkpoints", "5"])
    assert exit_.value.code == 2
    assert capsys.readouterr().err == "time_to_floors: --checkpoints: no model_5.pt in the run (latest: none)\n"
