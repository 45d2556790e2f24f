"""Every command of the README's tour writes under its run folder or where it is pointed, never into the checkout."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from hiwalk.deploy import cli as deploy_cli
from hiwalk.deploy import plot as plot_cli
from hiwalk.eval import cli as eval_cli
from hiwalk.eval import play
from hiwalk.mock import cli as mock_cli
from hiwalk.train import cli as train_cli

CHECKOUT = Path(__file__).resolve().parents[1]
SHIPPED_POLICY = CHECKOUT / "policies" / "hi_lstm.onnx"
# what running Python and pytest leaves in any checkout, and a developer's own runs: not a command's output
NOT_OUTPUT = ("__pycache__/", ".pytest_cache/", ".hypothesis/", ".venv/", ".cache/", ".ruff_cache/", "runs/",
              ".egg-info/", "MUJOCO_LOG.TXT")
TINY_TRAINING = ["env.num_envs=4", "runner.num_steps_per_env=4", "runner.max_iterations=1", "runner.logger=csv",
                 "algorithm.num_mini_batches=2", "algorithm.num_learning_epochs=1"]


def checkout_files() -> set[str]:
    """Every file git sees in the checkout that is not tracked as it was committed, ignored ones included."""
    status = subprocess.run(["git", "-C", str(CHECKOUT), "status", "--porcelain", "--ignored",
                             "--untracked-files=all"], capture_output=True, text=True, check=True).stdout
    return {line for line in status.splitlines() if not any(part in line for part in NOT_OUTPUT)}


@pytest.mark.skipif(shutil.which("git") is None or not (CHECKOUT / ".git").exists(), reason="not a git checkout")
def test_the_tour_leaves_the_checkout_as_it_was(tmp_path, monkeypatch, null_training_env):
    before = checkout_files()
    monkeypatch.chdir(tmp_path)  # a user's working directory: the default run folders are made here
    settings = [arg for setting in TINY_TRAINING for arg in ("--set", setting)]
    assert train_cli.main(["--run-name", "walk1", "--eager", *settings]) == 0
    assert train_cli.export_main(["runs/walk1"]) == 0
    assert eval_cli.main([str(SHIPPED_POLICY), "--episodes", "2", "--seconds", "1", "--trials", "random",
                          "--randomization", "off"]) == 0
    assert play.main([str(SHIPPED_POLICY), "--seconds", "0.5"]) == 0
    assert deploy_cli.main(["--can", "tour-vcan0", "--mock", "--lockstep", "--duration", "0.5"]) == 0
    [deploy_run] = (tmp_path / "runs" / "deploy").iterdir()
    assert plot_cli.main([str(deploy_run)]) == 0
    assert eval_cli.main(["--run", str(deploy_run)]) == 0
    assert mock_cli.main(["--can", "tour-mock-vcan0", "--interface", "virtual", "--seconds", "0.1"]) == 0

    assert checkout_files() == before
    assert (tmp_path / "runs" / "eval" / "hi_lstm" / "eval.json").is_file()
    assert (tmp_path / "runs" / "play" / "hi_lstm" / "tracking.png").is_file()
    assert (tmp_path / "runs" / "walk1" / "latest.onnx").is_file()
