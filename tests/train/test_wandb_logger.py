"""runner.logger: wandb (hiwalk-train --logger wandb) passes through to rsl-rl's W&B writer, metrics.csv kept;
without wandb installed, the run is refused in one line before it starts."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from hiwalk import extras
from hiwalk.train import cli
from hiwalk.train.null_env import null_env_for

TINY = ["env.num_envs=4", "runner.num_steps_per_env=8", "runner.max_iterations=2", "runner.save_interval=1",
        "algorithm.num_mini_batches=2", "algorithm.num_learning_epochs=1", "runner.experiment_name=hiwalk-test"]
TINY_ARGS = [arg for setting in TINY for arg in ("--set", setting)]


@pytest.fixture(autouse=True)
def null_training_env(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(cli, "_make_env", lambda cfg, robot, seed, compiled: null_env_for(cfg, robot, seed))


def test_a_tiny_training_logs_to_wandb_offline(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("wandb")  # hiwalk[dev] has it; the refusal below is tested either way
    monkeypatch.setenv("WANDB_MODE", "offline")
    monkeypatch.setenv("WANDB_DIR", str(tmp_path))
    monkeypatch.setenv("WANDB_SILENT", "true")
    monkeypatch.setenv("WANDB_CONSOLE", "off")  # W&B would otherwise capture the test session's stdout
    assert cli.main(["--runs-dir", str(tmp_path), "--run-name", "walk", "--eager", "--logger", "wandb",
                     *TINY_ARGS]) == 0
    [run] = (tmp_path / "wandb").glob("offline-run-*")
    [records] = run.glob("run-*.wandb")   # what `wandb sync` would upload: the scalars and the config in it
    deadline = time.monotonic() + 60  # W&B's service process may still be writing it on a loaded machine
    while b"train_cfg" not in records.read_bytes() and time.monotonic() < deadline:
        time.sleep(0.5)
    assert b"Perf/total_fps" in records.read_bytes() and b"train_cfg" in records.read_bytes()
    assert "Perf/total_fps" in (tmp_path / "walk" / "metrics.csv").read_text()  # metrics.csv as always
    assert {p.name for p in (run / "files").glob("model_*.pt")} == {"model_0.pt", "model_1.pt"}  # not the side files


def test_wandb_missing_is_one_line_before_the_run_starts(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    real = extras.find_spec
    monkeypatch.setattr(extras, "find_spec", lambda name: None if name == "wandb" else real(name))
    with pytest.raises(SystemExit) as stopped:
        cli.main(["--runs-dir", str(tmp_path), "--run-name", "walk", "--eager", "--set", "runner.logger=wandb",
                  *TINY_ARGS])
    assert stopped.value.code == 2
    assert capsys.readouterr().err == ("hiwalk-train: error: runner.logger: wandb needs wandb, not installed here: "
                                       "pip install 'hiwalk[wandb]'\n")
    assert not (tmp_path / "walk").exists()
