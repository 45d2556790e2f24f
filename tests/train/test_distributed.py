"""Training in several processes with rsl-rl's torch.distributed support: two torchrun processes on the CPU
(gloo), each its own environments and seed, train two iterations and end with the same parameters."""

import subprocess
import sys
from pathlib import Path

import pytest
import torch

from hiwalk.robot import load_robot
from hiwalk.train.config import ConfigError

TORCHRUN = Path(sys.executable).with_name("torchrun")

# Each process trains on the zero-cost env (its observations drawn from the process's seed, so the two see
# different data and only averaged gradients keep them equal) and saves what it ended with.
SCRIPT = """
import os, sys, torch
from pathlib import Path
from hiwalk.robot import load_robot
from hiwalk.train.config import apply_overrides, preset
from hiwalk.train.null_env import null_env_for
from hiwalk.train.runner import train

out = Path(sys.argv[1])
cfg = apply_overrides(preset("default"), ["env.num_envs=4", "runner.num_steps_per_env=8", "runner.max_iterations=2",
                                          "runner.save_interval=1", "algorithm.num_mini_batches=2",
                                          "algorithm.num_learning_epochs=1", "runner.logger=csv"])
seeds = []
def make_env(cfg, robot, seed):
    seeds.append(seed)
    return null_env_for(cfg, robot, seed)
runner = train(cfg, load_robot(), out / "run", make_env)
torch.save({"actor": runner.alg.actor.state_dict(), "seed": seeds[0]}, out / f"rank{os.environ['RANK']}.pt")
"""


@pytest.mark.skipif(not TORCHRUN.exists(), reason="torchrun not installed beside this Python")
def test_two_torchrun_processes_train_to_the_same_parameters(tmp_path):
    script = tmp_path / "train_rank.py"
    script.write_text(SCRIPT)
    result = subprocess.run([str(TORCHRUN), "--standalone", "--nproc_per_node", "2", str(script), str(tmp_path)],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    ranks = [torch.load(tmp_path / f"rank{r}.pt", weights_only=True) for r in (0, 1)]
    assert ranks[0]["seed"] != ranks[1]["seed"]
    first, second = ranks[0]["actor"], ranks[1]["actor"]
    assert first.keys() == second.keys()
    for name in first:
        assert torch.equal(first[name], second[name]), f"{name} differs between the processes"
    # rank 0 alone keeps the run, and training moved the parameters past its first checkpoint
    assert sorted(p.name for p in (tmp_path / "run").glob("model_*.pt")) == ["model_0.pt", "model_1.pt"]
    saved = torch.load(tmp_path / "run" / "model_0.pt", weights_only=True)["actor_state_dict"]
    assert any(not torch.equal(saved[name], first[name]) for name in first)


def test_under_torchrun_each_process_takes_its_own_gpu_and_only_rank_0_checks_the_run(tmp_path, monkeypatch):
    from hiwalk.train import cli

    (tmp_path / "walk").mkdir()   # rank 0 made it a moment ago
    (tmp_path / "walk" / "model_0.pt").write_bytes(b"")
    monkeypatch.setenv("WORLD_SIZE", "2")
    monkeypatch.setenv("RANK", "1")
    monkeypatch.setenv("LOCAL_RANK", "1")
    args = cli._train_parser().parse_args(["--device", "cuda", "--runs-dir", str(tmp_path), "--run-name", "walk"])
    cfg, run_dir = cli._resolve_run(args, load_robot())
    assert cfg.runner.device == "cuda:1" and run_dir == tmp_path / "walk"
    monkeypatch.setenv("RANK", "0")
    monkeypatch.setenv("LOCAL_RANK", "0")
    with pytest.raises(ConfigError):   # rank 0 refuses to start a new run over an old one
        cli._resolve_run(args, load_robot())
