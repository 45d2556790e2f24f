"""hiwalk-eval: the trials on an untrained exported policy (tiny batches), falls counted once per episode,
the refusals, the command line's outputs, and the metrics of deploy run folders (a synthetic one with known
answers and a real lockstep session on the mock)."""

from __future__ import annotations

import json
import math
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hiwalk.deploy.cli import run_session
from hiwalk.deploy.cycle_record import STATES, cycle_fields
from hiwalk.deploy.state_machine import State
from hiwalk.deploy.telemetry import CycleLog, EventLog, write_meta
from hiwalk.eval import cli
from hiwalk.eval.errors import EvalError
from hiwalk.eval.report import evaluate_run
from hiwalk.eval.rollout import (
    env_config,
    fallback_notice,
    hold_commands,
    load_policy,
    make_env,
    randomization_settings,
    rollout,
)
from hiwalk.eval.terrain_trials import TERRAIN_FLOORS
from hiwalk.eval.trials import FLOORS, EvalConfig, evaluate
from hiwalk.policy import PolicyMismatchError
from hiwalk.shipped import DEFAULT_POLICY
from hiwalk.train.config import GaitConfig

from ..deploy.conftest import ROBOT, as_digest_format, doctored_policy, policy_path, quick_options  # noqa: F401 (a fixture)

SIM_FLOORS = {"fall_rate", "vx_tracking_error", "yaw_rate_tracking_error", "push_survival",
              "arm_leg_correlation_left", "arm_leg_correlation_right", "swing_amplitude_deg_left",
              "swing_amplitude_deg_right", "gait_symmetry_index", "grid_vx_error", "grid_vy_error",
              "grid_yaw_rate_error", "stop_s", "stand_double_support", "stand_drift_speed", "stand_arm_swing_deg",
              "start_s", *TERRAIN_FLOORS}
REPORTED = {"foot_clearance_m", "foot_slip_m_s", "peak_torque_ratio", "peak_joint_speed_ratio", "mechanical_power_w",
            "cost_of_transport", "grid_fall_rate"}   # without floors
SIM_METRICS = SIM_FLOORS | REPORTED
RUN_METRICS = {"fall_rate", "yaw_rate_tracking_error", "arm_leg_correlation_left", "arm_leg_correlation_right",
               "swing_amplitude_deg_left", "swing_amplitude_deg_right", "hip_swing_symmetry_index"}
TINY = EvalConfig(episodes=4, episode_s=3.0, grid_episodes=1, grid_s=2.5, terrain_s=2.5)


@pytest.fixture(scope="module")
def report(policy_path):  # noqa: F811
    return evaluate(policy_path, TINY, ROBOT)


@pytest.fixture(scope="module")
def flailing_policy(policy_path, tmp_path_factory):  # noqa: F811
    """The untrained network with 8 times its action scale: it throws itself over within two seconds."""
    return doctored_policy(policy_path, tmp_path_factory.mktemp("flailing") / "flailing.onnx",
                           lambda data: data.update(action_scale=2.0))


def test_the_report_has_every_metric_with_its_floor_and_is_json(report):
    assert set(report.metrics) == SIM_METRICS
    assert {name for name, *_ in report.floors()} == SIM_FLOORS
    for name, value, _, passed in report.floors():
        low, high = FLOORS[name]
        assert passed == (np.isfinite(value) and (low is None or value >= low) and (high is None or value <= high))
    data = json.loads(json.dumps(report.to_dict(), allow_nan=False))
    assert data["config"]["episodes"] == TINY.episodes
    assert set(data["metrics"]) == SIM_METRICS
    push = data["details"]["push"]
    assert push["speeds"] == [0.5, 0.75, 1.0, 1.25, 1.5]
    assert push["pushed"] + push["falls_before_push"] == TINY.episodes * len(push["speeds"])
    assert data["metrics"]["push_survival"] == push["curve"]["1"]
    grid = data["details"]["grid"]
    assert len(grid["points"]) == 21 and grid["robots_per_point"] == 1


def test_an_untrained_policy_fails_the_floors(report):
    assert not report.passed
    # it holds the default pose: the arms hardly swing, a 1 m/s push throws it over, it walks nowhere
    assert report.metrics["swing_amplitude_deg_left"] < FLOORS["swing_amplitude_deg_left"][0]
    assert report.metrics["push_survival"] < FLOORS["push_survival"][0]
    verdicts = {name: passed for name, _, _, passed in report.floors()}
    assert not verdicts["grid_vx_error"] and not verdicts["grid_vy_error"]


def test_without_a_push_every_robot_survives_the_push_trial(policy_path):  # noqa: F811
    calm = evaluate(policy_path, replace(TINY, push_speed=0.0, randomization="off", trials=("push",)), ROBOT)
    assert calm.metrics == {"push_survival": 1.0}
    assert calm.details["push"]["curve"]["0"] == 1.0


def test_a_fall_ends_the_episode_and_counts_once(flailing_policy):
    policy = load_policy(flailing_policy, ROBOT, batch_size=4)
    nominal, _ = randomization_settings("off", policy.metadata, flailing_policy)
    env = make_env(env_config(policy.metadata, 4, 5.0, nominal), ROBOT, seed=3)
    counting = _CountingEnv(env)
    data = rollout(counting, policy, steps=250)
    assert data.fell.all()
    assert counting.dones > data.fell.sum()  # the env reset them and they fell again: not counted
    first_invalid = np.argmin(data.valid, axis=0)
    for robot, end in enumerate(first_invalid):  # valid until the first fall, never after
        assert data.valid[:end, robot].all() and not data.valid[end:, robot].any()
    report = evaluate(flailing_policy, replace(TINY, randomization="off", trials=("random",)), ROBOT)
    assert report.metrics["fall_rate"] == 1.0
    assert report.details["random_commands"]["falls"] == TINY.episodes


def test_held_commands_reach_every_robot_and_a_zero_one_stands(policy_path):  # noqa: F811
    policy = load_policy(policy_path, ROBOT, batch_size=3)
    held = {**policy.metadata.commands, "lin_vel_x": [0.0, 0.0], "lin_vel_y": [0.0, 0.0], "ang_vel_z": [0.0, 0.0],
            "standing_fraction": 0.0, "resample_interval_s": 2.0}   # as the trials hold them: no redraw
    env = make_env(env_config(policy.metadata, 3, 1.0, {"enabled": False}, held), ROBOT, seed=0)
    commands = np.array([[0.3, 0.0, 0.0], [0.0, -0.2, 0.5], [0.0, 0.0, 0.0]])
    seen = []

    def command(k):
        seen.append(env.commands.standing.numpy().copy())
        return commands * (k < 4)

    data = rollout(env, policy, 6, before_step=hold_commands(env, command))
    np.testing.assert_allclose(data.command[:4], np.broadcast_to(commands, (4, 3, 3)), atol=1e-7)
    assert not data.command[4:].any()
    assert env.commands.standing.all() and not seen[1][:2].any() and seen[1][2]


class _CountingEnv:
    """The env, counting every done it reports (falls after resets included)."""

    def __init__(self, env):
        self._env, self.dones = env, 0

    def __getattr__(self, name):
        return getattr(self._env, name)

    def step(self, actions):
        result = self._env.step(actions)
        self.dones += int(result[2].sum())
        return result


SWAPPED_ARMS = ["r_shoulder_pitch", "l_shoulder_pitch"]


def test_the_environment_is_rebuilt_from_the_policys_own_record(tmp_path, policy_path):  # noqa: F811
    def trained_otherwise(record: dict) -> None:
        record["randomization"]["friction"] = [0.9, 0.9]
        record["gait"]["arms"] = SWAPPED_ARMS

    policy = doctored_policy(policy_path, tmp_path / "latest.onnx", trained_otherwise)
    (tmp_path / "config.yaml").write_text("randomization:\n  friction: [0.2, 0.2]\n")  # not what it says
    metadata = load_policy(policy, ROBOT, 1).metadata
    table, source = randomization_settings("train", metadata, policy)
    assert source == "policy metadata" and fallback_notice(metadata, policy, source) is None
    assert table["friction"] == [0.9, 0.9] and table["enabled"]
    assert table["push_lin_vel"] == 0.0 and table["push_ang_vel"] == 0.0  # the trials push on their own
    cfg = env_config(metadata, 1, 1.0, table)
    assert cfg.randomization.friction == (0.9, 0.9) and list(cfg.gait.arms) == SWAPPED_ARMS
    assert cfg.gait.standing_clock == metadata.standing_clock == "holds"  # what hiwalk-export writes
    assert randomization_settings("off", metadata, policy)[0] == {"enabled": False}


def test_an_older_record_takes_the_run_config_beside_it_or_the_defaults_and_says_so(tmp_path):
    policy = tmp_path / "latest.onnx"
    doctored_policy(DEFAULT_POLICY, policy, as_digest_format)  # hiwalk-policy/2: no gait joints, no ranges
    metadata = load_policy(policy, ROBOT, 1).metadata
    assert randomization_settings("train", metadata, policy)[1] == "training defaults"
    (tmp_path / "config.yaml").write_text("randomization:\n  friction: [0.9, 0.9]\n  push_lin_vel: 0.7\n")
    table, source = randomization_settings("train", metadata, policy)
    assert source == str(tmp_path / "config.yaml")
    assert table["friction"] == [0.9, 0.9] and table["push_lin_vel"] == 0.0
    assert env_config(metadata, 1, 1.0, table).gait.arms == GaitConfig().arms
    assert env_config(metadata, 1, 1.0, table).gait.standing_clock == "runs"  # as it was trained
    notice = fallback_notice(metadata, policy, source)
    assert notice is not None and "\n" not in notice
    assert notice.startswith(f"{policy}: a hiwalk-policy/2 record carries no gait joints") and source in notice


def test_a_policy_for_another_robot_description_is_refused_in_one_line(policy_path, tmp_path, capsys):  # noqa: F811
    other = doctored_policy(policy_path, tmp_path / "other.onnx",
                            lambda data: data.update(description_hash="0123456789abcdef"))
    with pytest.raises(PolicyMismatchError, match="description hash 0123456789abcdef"):
        evaluate(other, TINY, ROBOT)
    with pytest.raises(SystemExit) as exit_info:
        cli.main([str(other), "--episodes", "2", "--seconds", "1"])
    assert exit_info.value.code == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and str(other) in error and "description hash" in error


def test_the_command_writes_eval_json_and_plots_under_runs(policy_path, tmp_path, capsys, monkeypatch):  # noqa: F811
    policy = tmp_path / "walker.onnx"
    shutil.copy(policy_path, policy)
    monkeypatch.chdir(tmp_path)  # a policy outside a training run: its results go to ./runs/eval/<stem>/
    assert cli.main([str(policy), "--episodes", "2", "--seconds", "2.5", "--grid-episodes", "1", "--grid-seconds",
                     "2.5", "--randomization", "off"]) == 0
    out = tmp_path / "runs" / "eval" / "walker"
    data = json.loads((out / "eval.json").read_text())
    assert set(data["metrics"]) == SIM_METRICS and data["config"]["randomization"] == "off"
    assert data["passed"] is False
    for name in ("arm_leg.png", "tracking.png", "grid.png", "push_curve.png", "floors.png"):
        assert (out / name).stat().st_size > 1000
    table = capsys.readouterr().out
    for name in SIM_METRICS:
        assert name in table
    assert "FAIL" in table
    assert "command grid: 1 robots per point" in table and "push curve (survival" in table
    assert table.count("FAIL v") >= 1    # grid points that miss a floor are marked


@pytest.mark.parametrize(("args", "message"), [
    (["--episodes", "0"], "--episodes: expected an integer >= 1"),
    (["--seconds", "-1"], "--seconds: expected a number of seconds > 0"),
    (["--randomization", "full"], "--randomization: invalid choice"),
    (["--walk-speed", "5"], "walk_speed: 5 m/s is outside the policy's trained forward range"),
    (["--grid-seconds", "1.5"], "--grid-seconds: expected a number of seconds > 2 (the settling time)"),
    (["--grid-episodes", "0"], "--grid-episodes: expected an integer >= 1"),
    (["--trials", "dance"], "--trials: invalid choice"),
    (["--run", "RUN"], "give either POLICY"),
])
def test_bad_arguments_are_one_line_errors(policy_path, tmp_path, capsys, args, message):  # noqa: F811
    argv = [str(policy_path), *[str(tmp_path) if a == "RUN" else a for a in args]]
    with pytest.raises(SystemExit) as exit_info:
        cli.main(argv)
    assert exit_info.value.code == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and message in error


@pytest.mark.parametrize("target", ["missing.onnx", "--run"])
def test_missing_inputs_are_one_line_errors(tmp_path, capsys, target):
    argv = [str(tmp_path / "missing.onnx")] if target == "missing.onnx" else ["--run", str(tmp_path)]
    with pytest.raises(SystemExit) as exit_info:
        cli.main(argv)
    assert exit_info.value.code == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and str(tmp_path) in error


# ---------------------------------------------------------------------------------------------- run folders

def synthetic_run(folder: Path, dt: float = 0.02, seconds: float = 10.0, gait: dict | None = None) -> Path:
    """A deploy run with known answers: 1 s standing, then walking (0.3, 0, 0.2) with the gyro 0.05 rad/s
    fast, hips swinging 0.3 / 0.2 rad, each arm with the opposite hip (15 / 10 deg), and a tilt trip. `gait`:
    the gait joints its policy record names (None: a hiwalk-policy/2 record, which names none)."""
    folder.mkdir()
    policy = {"policy_rate_hz": 1 / dt, "cycle_time": 0.5, **({} if gait is None else {"gait": gait})}
    write_meta(folder, {"robot": ROBOT.name, "policy": "synthetic.onnx", "joint_names": ROBOT.joint_names,
                        "policy_joint_names": ROBOT.policy_joint_names,
                        "states": [s.value for s in STATES], "exit": "safety", "message": "tilt",
                        "policy_metadata": policy})
    events = EventLog(folder)
    events.write(seconds, "trip", cause="tilt", detail="tilt 0.7 rad")
    events.close()
    log = CycleLog(folder, cycle_fields(len(ROBOT.joints), len(ROBOT.policy_joints)))
    joint = ROBOT.joint_names.index
    for k in range(round(seconds / dt)):
        t = k * dt
        walking = t >= 1.0
        phase = 2 * np.pi * t / 0.5
        position = np.zeros(len(ROBOT.joints))
        position[joint("l_hip_pitch")], position[joint("r_hip_pitch")] = 0.3 * np.sin(phase), -0.2 * np.sin(phase)
        position[joint("l_shoulder_pitch")] = -np.radians(15) * np.sin(phase)   # with the right hip
        position[joint("r_shoulder_pitch")] = np.radians(10) * np.sin(phase)    # with the left hip
        command = np.array([0.3, 0.0, 0.2]) if walking else np.full(3, np.nan)
        gyro = [0.0, 0.0, 0.25 if walking else 0.0]
        state = STATES.index(State.WALK if walking else State.STAND)
        log.record({"time": t, "state": state, "position": position, "command": command, "imu_gyro": gyro})
        if log.full:
            log.flush()
    log.flush()
    return folder


def test_a_run_folder_is_scored_with_the_same_definitions(tmp_path):
    report = evaluate_run(synthetic_run(tmp_path / "run"))
    metrics = report.metrics
    assert set(metrics) == RUN_METRICS
    assert metrics["fall_rate"] == 1.0  # tilt trip
    assert metrics["yaw_rate_tracking_error"] == pytest.approx(0.05, abs=1e-6)
    assert metrics["arm_leg_correlation_left"] == pytest.approx(1.0)
    assert metrics["arm_leg_correlation_right"] == pytest.approx(1.0)
    assert metrics["swing_amplitude_deg_left"] == pytest.approx(30.0, rel=0.01)
    assert metrics["swing_amplitude_deg_right"] == pytest.approx(20.0, rel=0.01)
    assert metrics["hip_swing_symmetry_index"] == pytest.approx(100 * 0.1 / 0.25, rel=0.01)
    assert report.details["walking_s"] == pytest.approx(9.0)
    assert [trip["cause"] for trip in report.details["trips"]] == ["tilt"]


def test_a_run_is_scored_on_the_gait_joints_its_policy_record_names(tmp_path):
    defaults = GaitConfig()
    gait = {"left_leg": list(defaults.left_leg), "right_leg": list(defaults.right_leg), "arms": SWAPPED_ARMS}
    metrics = evaluate_run(synthetic_run(tmp_path / "run", gait=gait)).metrics
    assert metrics["swing_amplitude_deg_left"] == pytest.approx(20.0, rel=0.01)  # the joint it calls left
    assert metrics["swing_amplitude_deg_right"] == pytest.approx(30.0, rel=0.01)


def test_the_command_scores_a_real_lockstep_session(policy_path, tmp_path, capsys):  # noqa: F811
    options = quick_options(policy_path, tmp_path / "runs", command="0.3,0,0")
    run_session(replace(options, loop=replace(options.loop, duration_s=4.5)))
    (folder,) = (tmp_path / "runs").iterdir()
    capsys.readouterr()
    assert cli.main(["--run", str(folder)]) == 0
    data = json.loads((folder / "eval" / "eval.json").read_text())
    assert set(data["metrics"]) == RUN_METRICS
    assert data["details"]["walking_s"] > 2.0
    tilted = any(trip["cause"] == "tilt" for trip in data["details"]["trips"])
    assert data["metrics"]["fall_rate"] == float(tilted)
    assert data["metrics"]["yaw_rate_tracking_error"] is not None and math.isfinite(
        data["metrics"]["yaw_rate_tracking_error"])
    assert (folder / "eval" / "floors.png").is_file()
    assert "fall_rate" in capsys.readouterr().out


def test_tracking_scores_the_cycle_mean_velocity_not_the_sway_within_a_step():
    from hiwalk.eval.metrics import tracking_metrics
    from hiwalk.eval.rollout import Rollout

    dt, cycle, steps = 0.02, 0.5, 300
    t = dt * np.arange(1, steps + 1)[:, None]
    command = np.zeros((steps, 1, 3))
    command[..., 0], command[..., 2] = 0.4, 0.3
    sway = np.sin(2 * np.pi * t / cycle)     # one surge and one yaw sway per gait cycle
    slow = 0.05                               # the walk itself is 0.05 m/s too slow
    data = Rollout(dt=dt, valid=np.ones((steps, 1), bool), fell=np.zeros(1, bool), command=command,
                   vx=0.4 - slow + 0.3 * sway, yaw_rate=0.3 + 0.5 * sway,
                   shoulder_pitch=np.zeros((steps, 1, 2)), hip_pitch=np.zeros((steps, 1, 2)),
                   foot_contact=np.zeros((steps, 1, 2), bool), qpos=None)
    metrics = tracking_metrics(data, cycle)
    assert metrics["vx_tracking_error"] == pytest.approx(slow, abs=1e-9)
    assert metrics["yaw_rate_tracking_error"] == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize(("settings", "message"), [
    ({"episodes": 0}, "eval.episodes: expected greater than or equal to 1, got 0"),
    ({"episodes": True}, "eval.episodes: expected a valid integer, got True"),
    ({"randomization": "full"}, "eval.randomization: expected 'train' or 'off', got 'full'"),
    ({"trials": ("grid", "sprint")}, "got 'sprint'"),
    ({"trials": ()}, "eval.trials: expected at least 1 items, got 0"),
    ({"grid_s": 1.0}, "eval.grid_s: expected greater than 2"),
    ({"push_speed": float("nan")}, "eval.push_speed: expected a finite number, got nan"),
])
def test_an_eval_config_is_a_schema_whose_errors_are_one_line(settings, message):
    with pytest.raises(EvalError) as caught:
        EvalConfig(**settings)
    assert message in str(caught.value) and "\n" not in str(caught.value)
