"""benchmarks/reward_audit.py: the command option, the columns, and the rates it measures on the shipped policy."""

import argparse
import importlib.util
import sys
from pathlib import Path

import pytest
import yaml

from hiwalk.robot import load_robot
from hiwalk.shipped import DEFAULT_POLICY
from hiwalk.train.config import TrainConfig

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "reward_audit.py"
_spec = importlib.util.spec_from_file_location("reward_audit", SCRIPT)
reward_audit = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = reward_audit
_spec.loader.exec_module(reward_audit)


def test_a_command_is_a_name_and_three_finite_numbers():
    assert reward_audit._command("turn=0,0,0.8") == ("turn", (0.0, 0.0, 0.8))
    for bad in ("turn=0,0", "=0,0,0.8", "turn", "turn=a,0,0", "turn=nan,0,0", "turn=0,0,0,0"):
        with pytest.raises(argparse.ArgumentTypeError, match="expected NAME=VX,VY,WZ"):
            reward_audit._command(bad)


def test_columns_are_the_stems_unless_two_are_the_same():
    paths = [Path("a/model_5.onnx"), Path("b/model_5.onnx"), Path("b/model_9.onnx")]
    assert reward_audit.column_names(paths) == ["a/model_5.onnx", "b/model_5.onnx", "model_9"]


@pytest.fixture(scope="module")
def robot():
    return load_robot()


def test_rates_are_per_second_of_the_measured_stretch(robot):
    # standing still, tracking_lin_vel's exp(-k |v|^2) is about 1: its rate is about its weight (1.5 a second)
    standing = reward_audit.audit(DEFAULT_POLICY, (0.0, 0.0, 0.0), robot, robots=2, seconds=3.0, seed=0)
    assert standing.falls == 0
    assert 1.4 < standing.rates["tracking_lin_vel"] <= 1.5
    assert abs(standing.achieved) < 0.05
    assert standing.total == pytest.approx(sum(standing.rates.values()))


def test_a_turning_policy_turns_and_earns_the_turn(robot):
    turning = reward_audit.audit(DEFAULT_POLICY, (0.0, 0.0, 0.8), robot, robots=2, seconds=3.0, seed=0)
    assert turning.achieved > 0.6
    assert turning.rates["tracking_cycle_ang_vel"] > 1.0    # of 2.0: within the cycle-mean tracking scale


def test_the_reward_can_come_from_a_run_config(robot):
    weights = {**TrainConfig().to_dict()["rewards"]["weights"], "tracking_lin_vel": 3.0}
    rewards = {**TrainConfig().to_dict()["rewards"], "weights": weights}
    doubled = reward_audit.audit(DEFAULT_POLICY, (0.0, 0.0, 0.0), robot, robots=2, seconds=3.0, seed=0,
                                 rewards=rewards)
    assert 2.8 < doubled.rates["tracking_lin_vel"] <= 3.0


def test_a_bad_config_is_one_line(tmp_path, capsys):
    config = tmp_path / "config.yaml"
    config.write_text(yaml.safe_dump({"env": {"num_envs": 4}}))
    with pytest.raises(SystemExit) as exit_info:
        reward_audit.main([str(DEFAULT_POLICY), "--config", str(config)])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith(f"reward_audit: {config}: not a training config with a rewards section")
    assert len(err.strip().splitlines()) == 1
