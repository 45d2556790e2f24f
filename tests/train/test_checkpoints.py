"""Checkpoints are data, never code: a `.pt` whose pickle would run something is refused with one line by
every command that reads checkpoints (hiwalk-export, hiwalk-play, hiwalk-train --resume), and nothing runs."""

from __future__ import annotations

import builtins
from pathlib import Path

import pytest
import torch

from hiwalk.eval import play
from hiwalk.robot import load_robot
from hiwalk.train import cli
from hiwalk.train.config import apply_overrides, preset
from hiwalk.train.null_env import null_env_for
from hiwalk.train.runner import CheckpointError, load_checkpoint, save_config, train

ROBOT = load_robot()
TINY = ["env.num_envs=4", "runner.num_steps_per_env=4", "runner.max_iterations=2", "runner.logger=csv",
        "algorithm.num_mini_batches=2", "algorithm.num_learning_epochs=1", "model.arch=mlp"]


class CreatesAFile:
    """Unpickling this calls open(marker, "w"): the file exists afterwards exactly when the pickle ran."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return builtins.open, (str(self.marker), "w")


@pytest.fixture
def malicious_run(tmp_path: Path) -> tuple[Path, Path]:
    """A run folder whose only checkpoint carries the payload beside real-looking contents; and the marker."""
    run_dir, marker = tmp_path / "run", tmp_path / "executed"
    save_config(apply_overrides(preset("default"), TINY), run_dir)
    torch.save({"iter": 0, "infos": {"env_steps": 16}, "actor_state_dict": {"w": torch.zeros(2)},
                "payload": CreatesAFile(marker)}, run_dir / "model_0.pt")
    assert not marker.exists()
    return run_dir, marker


def test_load_checkpoint_refuses_the_payload_in_one_line_and_runs_nothing(malicious_run):
    run_dir, marker = malicious_run
    with pytest.raises(CheckpointError, match=r"model_0\.pt: refused: a checkpoint holds tensors and plain data "
                                              r"only \(Unsupported global: GLOBAL (io|builtins)\.open") as caught:
        load_checkpoint(run_dir / "model_0.pt")
    assert "\n" not in str(caught.value)
    assert not marker.exists()


def test_hiwalk_export_refuses_it(malicious_run, capsys):
    run_dir, marker = malicious_run
    with pytest.raises(SystemExit) as caught:
        cli.export_main([str(run_dir)])
    err = capsys.readouterr().err
    assert caught.value.code == 2 and err.count("\n") == 1 and "model_0.pt: refused" in err
    assert not marker.exists()


def test_hiwalk_play_on_the_checkpoint_refuses_it(malicious_run, capsys):
    run_dir, marker = malicious_run
    with pytest.raises(SystemExit) as caught:
        play.main([str(run_dir / "model_0.pt"), "--seconds", "0.1"])
    assert caught.value.code == 2 and "model_0.pt: refused" in capsys.readouterr().err
    assert not marker.exists()


def test_resuming_from_it_refuses_it(malicious_run):
    run_dir, marker = malicious_run
    cfg = apply_overrides(preset("default"), TINY)
    with pytest.raises(CheckpointError, match=r"model_0\.pt: refused"):
        train(cfg, ROBOT, run_dir, null_env_for, resume=True)
    assert not marker.exists()


@pytest.mark.parametrize(("contents", "message"), [
    (b"not a checkpoint", "refused: a checkpoint holds tensors and plain data only"),
    (None, "not a checkpoint of this runner"),
])
def test_other_bad_files_are_one_line_too(tmp_path, contents, message):
    path = tmp_path / "model_0.pt"
    if contents is None:
        torch.save([1, 2, 3], path)
    else:
        path.write_bytes(contents)
    with pytest.raises(CheckpointError, match=message) as caught:
        load_checkpoint(path)
    assert "\n" not in str(caught.value)


def test_a_checkpoint_of_other_networks_is_refused_by_the_runner(tmp_path, capsys):
    run_dir = tmp_path / "run"
    train(apply_overrides(preset("default"), TINY), ROBOT, run_dir, null_env_for)
    save_config(apply_overrides(preset("default"), [*TINY, "model.arch=gru"]), run_dir)
    with pytest.raises(SystemExit):
        cli.export_main([str(run_dir)])
    assert "model_1.pt: does not fit this run's networks" in capsys.readouterr().err
