"""The training config: presets, CLI overrides, one-line errors naming the field, timing from robot.yaml."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from hiwalk.robot import read_robot
from hiwalk.train.config import (
    ConfigError,
    EnvConfig,
    TrainConfig,
    apply_overrides,
    control_timing,
    list_config,
    parse_override,
    preset,
)

ROBOT = read_robot()


def test_paper_preset_is_table_ii() -> None:
    cfg = preset("paper")
    assert cfg.env.num_envs == 4096
    assert cfg.algorithm.num_learning_epochs == 2
    assert (cfg.algorithm.gamma, cfg.algorithm.lam) == (0.994, 0.95)
    assert (cfg.algorithm.entropy_coef, cfg.algorithm.learning_rate) == (0.001, 1e-5)
    assert (cfg.model.arch, cfg.model.rnn_hidden_dim) == ("lstm", 128)
    assert (cfg.observation.actor_dim, cfg.observation.critic_dim) == (795, 276)


def test_default_preset_uses_single_frames() -> None:
    cfg = preset("default")
    assert (cfg.observation.actor_dim, cfg.observation.critic_dim) == (53, 92)


def test_overrides_are_typed_from_yaml() -> None:
    cfg = apply_overrides(preset("default"), [
        "env.num_envs=256", "env.policy_rate_hz=100", "randomization.friction=[0.5, 1]",
        "randomization.enabled=false", "rewards.weights.joint_pos=2", "model.actor_hidden_dims=[64, 64]",
        "gait.arms=[l_shoulder_pitch, r_shoulder_pitch]", "commands.lin_vel_x=[0, 1]",
    ])
    assert cfg.env.num_envs == 256
    assert cfg.env.policy_rate_hz == 100.0
    assert cfg.randomization.friction == (0.5, 1.0)
    assert cfg.randomization.enabled is False
    assert cfg.rewards.weights["joint_pos"] == 2.0
    assert cfg.model.actor_hidden_dims == (64, 64)
    assert cfg.commands.lin_vel_x == (0.0, 1.0)


def test_changing_the_layout_brings_its_frame_counts() -> None:
    cfg = apply_overrides(preset("default"), ["observation.layout=paper"])
    assert (cfg.observation.actor_frames, cfg.observation.critic_frames) == (15, 3)
    cfg = apply_overrides(preset("default"), ["observation.layout=paper", "observation.actor_frames=5"])
    assert (cfg.observation.actor_frames, cfg.observation.critic_frames) == (5, 3)


def test_round_trip_through_json() -> None:
    cfg = apply_overrides(preset("paper"), ["randomization.encoder_bias=[-0.01, 0.03]"])
    again = TrainConfig.from_dict(json.loads(json.dumps(cfg.to_dict())))
    assert again == cfg


@pytest.mark.parametrize(("override", "message"), [
    ("env.num_envs=0", "env.num_envs: expected greater than or equal to 1, got 0"),
    ("env.num_envs=many", "env.num_envs: expected a valid integer, got 'many'"),
    ("env.episode_length_s=-1", "env.episode_length_s: expected greater than 0, got -1"),
    ("env.num_env=3", "env.num_env: unknown setting (did you mean env.num_envs?)"),
    ("envv.num_envs=3", "envv: unknown setting (did you mean env?)"),
    ("randomization.friction=[2, 1]", "randomization.friction: expected low <= high, got [2.0, 1.0]"),
    ("randomization.friction=0.5", "randomization.friction: expected [low, high], got 0.5"),
    ("randomization.friction=[-1, 1]", "randomization.friction[0]: expected greater than or equal to 0, got -1"),
    ("randomization.action_latency_physics_steps=[0, 1.5]",
     "randomization.action_latency_physics_steps[1]: expected a valid integer, got 1.5"),
    ("randomization.enabled=maybe", "randomization.enabled: expected a valid boolean, got 'maybe'"),
    ("commands.standing_fraction=1.5", "commands.standing_fraction: expected less than or equal to 1, got 1.5"),
    ("commands.standing_deadband=[0.1, 0.1]", "commands.standing_deadband: expected at least 3 items, got 2"),
    ("commands.standing_deadband=[0.1, 2, 0.2]",   # a policy file holds at most 1
     "commands.standing_deadband[1]: expected less than or equal to 1, got 2"),
    ("gait.left_leg=[l_hip_pitch]", "gait.left_leg: expected at least 3 items, got 1"),
    ("observation.layout=wide", "observation.layout: expected one of paper, lean, got 'wide'"),
    ("rewards.weights.jump=1", "rewards.weights.jump: unknown setting"),
    ("rewards.tracking_sharpness=0", "rewards.tracking_sharpness: expected greater than 0, got 0"),
    ("model.arch=transformer", "model.arch: expected 'lstm', 'gru', 'mlp' or 'cnn1d', got 'transformer'"),
    ("runner.device=tpu", "runner.device: expected cpu or cuda[:N], got 'tpu'"),
    ("env.num_envs", "--set 'env.num_envs': expected section.field=value"),
])
def test_bad_value_names_the_field_in_one_line(override: str, message: str) -> None:
    with pytest.raises(ConfigError) as error:
        apply_overrides(preset("default"), [override])
    assert str(error.value).startswith(message)
    assert "\n" not in str(error.value)


def test_tables_built_in_code_are_checked_too() -> None:
    with pytest.raises(ConfigError, match=r"^env\.fall_tilt: "):
        EnvConfig(fall_tilt=4.0)
    cfg = preset("default")
    cfg.env.num_envs = -3
    with pytest.raises(ConfigError, match=r"^env\.num_envs: "):
        cfg.validate()


def test_unknown_preset() -> None:
    with pytest.raises(ConfigError, match=r"^preset: expected one of default, paper"):
        preset("fast")


def test_parse_override_keeps_strings_and_reads_null() -> None:
    assert parse_override("runner.experiment_name=walk-1") == ("runner.experiment_name", "walk-1")
    assert parse_override("env.physics_timestep=null") == ("env.physics_timestep", None)


def test_timing_follows_robot_yaml_unless_configured() -> None:
    timing = control_timing(EnvConfig(), ROBOT)
    assert (timing.policy_rate_hz, timing.physics_timestep, timing.decimation) == (50.0, 0.005, 4)
    assert timing.policy_dt == pytest.approx(0.02)
    timing = control_timing(EnvConfig(policy_rate_hz=100.0, physics_timestep=0.002), ROBOT)
    assert timing.decimation == 5
    with pytest.raises(ConfigError, match=r"^env\.physics_timestep: 0\.003 s gives 6\.667 physics steps"):
        control_timing(EnvConfig(physics_timestep=0.003), ROBOT)


def test_list_config_gives_every_setting_its_value_type_and_meaning() -> None:
    cfg = apply_overrides(preset("paper"), ["env.num_envs=64"])
    lines = list_config(cfg)
    expected = set()
    for section, settings in cfg.to_dict().items():
        for name, value in settings.items():
            keys = [f"{name}.{key}" for key in value] if isinstance(value, dict) else [name]
            expected.update(f"{section}.{key}" for key in keys)
    assert {line.split(" = ")[0] for line in lines} == expected
    assert all(len(line.split("  ")) == 3 and line.split("  ")[2] for line in lines), "a meaning on every line"
    assert "env.num_envs = 64  (integer)  parallel environments" in lines
    assert any(line.startswith('model.arch = "lstm"  (one of lstm, gru, mlp, cnn1d)  ') for line in lines)
    assert any(line.startswith("env.policy_rate_hz = null  (number or null)  ") for line in lines)
    assert any(line.startswith("randomization.friction = [0.3, 1.5]  ([number, number])  ") for line in lines)
    assert any(line.startswith("rewards.weights.joint_pos = 1.2  (number)  ") for line in lines)


def test_list_config_runs_without_torch_or_mujoco() -> None:
    blocked = ("torch", "tensordict", "rsl_rl", "mujoco")
    code = (f"import sys\nsys.modules.update(dict.fromkeys({blocked!r}))\nfrom hiwalk.train.cli import main\n"
            "sys.exit(main(['--list-config', '--preset', 'paper', '--set', 'runner.seed=3']))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "\nenv.num_envs = 4096  (integer)" in done.stdout and "\nrunner.seed = 3  (integer)" in done.stdout
