"""The files a training run rewrites survive a kill: config.yaml is written whole or not at all, the side files
of interrupted writes are removed at the next start, and a metrics row cut short is dropped on resume."""

from __future__ import annotations

from pathlib import Path

import pytest

from hiwalk.train import cli
from hiwalk.train.config import preset
from hiwalk.train.runner import CONFIG_FILE, METRICS_FILE, RunLogWriter, parse_metrics, save_config

TINY = ["env.num_envs=4", "runner.num_steps_per_env=8", "runner.max_iterations=1", "runner.save_interval=1",
        "algorithm.num_mini_batches=2", "algorithm.num_learning_epochs=1", "runner.logger=csv"]


def test_a_config_write_that_fails_leaves_the_old_file_whole(tmp_path, monkeypatch):
    save_config(preset("default"), tmp_path)
    before = (tmp_path / CONFIG_FILE).read_text()
    real_write = Path.write_text

    def killed_half_way(path: Path, text: str, *args, **kwargs):
        real_write(path, text[: len(text) // 2])
        raise KeyboardInterrupt  # the process dies mid-write

    monkeypatch.setattr(Path, "write_text", killed_half_way)
    with pytest.raises(KeyboardInterrupt):
        save_config(preset("paper"), tmp_path)
    monkeypatch.undo()
    assert (tmp_path / CONFIG_FILE).read_text() == before


def test_the_side_files_of_interrupted_writes_are_removed_at_the_next_start(tmp_path, capsys, null_training_env):
    base = ["--runs-dir", str(tmp_path), "--run-name", "walk", "--eager"]
    assert cli.main([*base, *[a for s in TINY for a in ("--set", s)]]) == 0
    run = tmp_path / "walk"
    left = [run / ".model_1.pt.partial", run / ".latest.onnx.partial", run / f".{CONFIG_FILE}.partial"]
    for path in left:
        path.write_bytes(b"half a file")
    capsys.readouterr()
    assert cli.main([*base, "--resume", "--max-iterations", "2"]) == 0
    assert not any(path.exists() for path in left)
    out = capsys.readouterr().out
    assert all(f"removed {path.name}: a write that a kill interrupted" in out for path in left)


def test_a_metrics_row_cut_short_is_dropped_when_the_run_goes_on(tmp_path):
    path = tmp_path / METRICS_FILE
    path.write_text("iteration,tag,value\n0,Loss/value,0.5\n1,Loss/val")
    writer = RunLogWriter(str(tmp_path), tensorboard=False)
    writer.add_scalar("Loss/value", 0.25, 1)
    writer.stop()
    assert parse_metrics(path.read_text()) == {"Loss/value": {0: 0.5, 1: 0.25}}
