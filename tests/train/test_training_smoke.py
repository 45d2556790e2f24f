"""Short trainings: a run directory with checkpoints, a parity-checked ONNX policy, resume, interrupt, CLI."""

import csv
import time

import pytest
import torch

from hiwalk.policy import OnnxPolicy, check_compatible
from hiwalk.robot import load_robot
from hiwalk.train import cli
from hiwalk.train.config import apply_overrides, preset
from hiwalk.train.env import HiWalkEnv
from hiwalk.train.errors import CheckpointError
from hiwalk.train.null_env import null_env_for
from hiwalk.train.runner import POLICY_FILE, checkpoints, load_config, train

ROBOT = load_robot()
TINY = ["env.num_envs=4", "runner.num_steps_per_env=8", "runner.max_iterations=2", "runner.save_interval=1",
        "algorithm.num_mini_batches=2", "algorithm.num_learning_epochs=1", "runner.logger=csv"]
TINY_ARGS = [arg for setting in TINY for arg in ("--set", setting)]


def tiny(layout: str = "lean", arch: str = "lstm", *extra: str):
    return apply_overrides(preset("default"), [f"observation.layout={layout}", f"model.arch={arch}", *TINY,
                                               *extra])


def real_env(cfg, robot, seed):
    return HiWalkEnv(cfg, robot, seed=seed)


def logged_iterations(run_dir) -> list[int]:
    with (run_dir / "metrics.csv").open() as f:
        return sorted({int(row["iteration"]) for row in csv.DictReader(f) if row["tag"] == "Perf/total_fps"})


@pytest.mark.parametrize("layout", ["lean", "paper"])
def test_a_short_real_training_leaves_checkpoints_and_a_policy_that_fits_the_robot(tmp_path, capsys, layout):
    run_dir = tmp_path / "run"
    train(tiny(layout), ROBOT, run_dir, real_env)
    assert [it for it, _ in checkpoints(run_dir)] == [0, 1]
    assert load_config(run_dir) == tiny(layout)
    policy = OnnxPolicy(run_dir / POLICY_FILE)  # export_policy already checked parity against torch
    check_compatible(policy.metadata, ROBOT)
    assert (policy.metadata.iteration, policy.metadata.env_steps) == (1, 2 * 8 * 4)
    assert policy.metadata.obs_dim == tiny(layout).observation.actor_dim
    out = capsys.readouterr().out
    assert "[run] it 2/2  steps 64" in out and "steps/s" in out and "ETA" in out
    assert "Learning iteration" not in out  # rsl-rl's multi-line report goes to rsl_rl.log
    assert "Learning iteration 1/2" in (run_dir / "rsl_rl.log").read_text()
    assert logged_iterations(run_dir) == [0, 1]


def test_resume_continues_after_the_latest_checkpoint(tmp_path):
    run_dir = tmp_path / "run"
    cfg = tiny("lean", "gru")
    train(cfg, ROBOT, run_dir, null_env_for)
    weights = torch.load(run_dir / "model_1.pt", weights_only=True)["actor_state_dict"]
    longer = apply_overrides(cfg, ["runner.max_iterations=4"])
    runner = train(longer, ROBOT, run_dir, null_env_for, resume=True)
    assert [it for it, _ in checkpoints(run_dir)] == [0, 1, 2, 3]
    assert logged_iterations(run_dir) == [0, 1, 2, 3]
    assert runner.logger.iterations_logged == 2
    assert OnnxPolicy(run_dir / POLICY_FILE).metadata.iteration == 3
    resumed = torch.load(run_dir / "model_2.pt", weights_only=True)
    assert resumed["iter"] == 2 and resumed["infos"]["env_steps"] == 3 * 8 * 4
    assert any(not torch.equal(weights[k], resumed["actor_state_dict"][k]) for k in weights)


def test_an_interrupt_saves_the_last_finished_iteration(tmp_path):
    steps_before_interrupt = 8 * 3 + 2  # inside the fourth iteration

    def interrupted_env(cfg, robot, seed):
        env = null_env_for(cfg, robot, seed)
        step, calls = env.step, [0]

        def step_then_interrupt(actions):
            calls[0] += 1
            if calls[0] > steps_before_interrupt:
                raise KeyboardInterrupt
            return step(actions)

        env.step = step_then_interrupt
        return env

    run_dir = tmp_path / "run"
    cfg = tiny("lean", "mlp", "runner.max_iterations=5", "runner.save_interval=100")
    with pytest.raises(KeyboardInterrupt):
        train(cfg, ROBOT, run_dir, interrupted_env)
    assert [it for it, _ in checkpoints(run_dir)] == [0, 2]
    assert OnnxPolicy(run_dir / POLICY_FILE).metadata.iteration == 2
    assert not list(run_dir.glob(".*partial"))
    train(cfg, ROBOT, run_dir, null_env_for, resume=True)
    assert checkpoints(run_dir)[-1][0] == 4


def test_cli_trains_resumes_and_exports(tmp_path, capsys, null_training_env):
    base = ["--runs-dir", str(tmp_path), "--run-name", "walk"]
    assert cli.main([*base, "--arch", "gru", *TINY_ARGS]) == 0
    assert cli.main([*base, "--resume", "--max-iterations", "3"]) == 0
    assert load_config(tmp_path / "walk").runner.max_iterations == 3
    assert checkpoints(tmp_path / "walk")[-1][0] == 2
    assert cli.export_main([str(tmp_path / "walk"), "--checkpoint", "model_1.pt"]) == 0
    assert OnnxPolicy(tmp_path / "walk" / "model_1.onnx").metadata.iteration == 1
    assert "model_1.onnx: gru policy, iteration 1, 53 -> 14, parity checked" in capsys.readouterr().out


@pytest.mark.parametrize(("args", "message"), [
    (["--set", "env.num_envs=0"], "env.num_envs: expected greater than or equal to 1, got 0"),
    (["--set", "model.archh=gru"], "model.archh: unknown setting (did you mean model.arch?)"),
    (["--arch", "cnn1d"], "model.arch: cnn1d convolves over the frame history"),
    (["--resume"], "--resume: name the run to continue with --run-name"),
    (["--run-name", "nothing", "--resume"], "config.yaml: no such file"),
    (["--max-iterations", "0"], "--max-iterations: expected an integer >= 1, got 0"),
])
def test_cli_refuses_bad_input_in_one_line(tmp_path, capsys, args, message):
    with pytest.raises(SystemExit) as caught:
        cli.main(["--runs-dir", str(tmp_path), *args])
    err = capsys.readouterr().err
    assert caught.value.code == 2 and message in err and err.count("\n") == 1 and "Traceback" not in err


def test_cli_will_not_overwrite_a_run_or_change_it_on_resume(tmp_path, capsys, null_training_env):
    base = ["--runs-dir", str(tmp_path), "--run-name", "walk"]
    assert cli.main([*base, "--arch", "mlp", *TINY_ARGS]) == 0
    capsys.readouterr()
    for extra, message in ((["--arch", "mlp"], "already holds a run (model_1.pt); pass --resume"),
                           (["--resume", "--arch", "gru"], "--preset, --arch and --set apply to new runs")):
        with pytest.raises(SystemExit):
            cli.main([*base, *extra])
        assert message in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.export_main([str(tmp_path / "walk"), "--checkpoint", "model_7.pt"])
    assert "--checkpoint: " in capsys.readouterr().err


def test_background_training_detaches_and_logs_to_the_run(tmp_path, capsys):
    args = ["--runs-dir", str(tmp_path), "--run-name", "bg", "--background", "--max-iterations", "1", "--eager",
            *TINY_ARGS]
    assert cli.main(args) == 0
    assert "training in the background, pid" in capsys.readouterr().out
    log = tmp_path / "bg" / "train.log"
    deadline = time.monotonic() + 120
    while "done:" not in log.read_text() and time.monotonic() < deadline:
        time.sleep(0.5)
    assert f"[bg] done: {tmp_path / 'bg' / POLICY_FILE}" in log.read_text()
    assert "[bg] it 1/1" in log.read_text()


def test_a_resumed_run_keeps_the_push_levels_of_its_checkpoint(tmp_path):
    run_dir = tmp_path / "run"
    cfg = tiny("lean", "mlp")
    train(cfg, ROBOT, run_dir, real_env)
    checkpoint = run_dir / "model_1.pt"
    saved = torch.load(checkpoint, weights_only=True)
    assert saved["infos"]["curriculum"]["push_level"].shape == (cfg.env.num_envs,)
    levels = torch.tensor([0.5, 0.6, 0.9, 1.0])
    saved["infos"]["curriculum"]["push_level"] = levels  # as a longer run would have left them
    torch.save(saved, checkpoint)
    resumed = train(cfg, ROBOT, run_dir, real_env, resume=True)  # max_iterations reached: resume, no learning
    torch.testing.assert_close(resumed.env.randomizer.push_level, levels)
    saved["infos"]["curriculum"]["push_level"] = "high"
    torch.save(saved, checkpoint)
    with pytest.raises(CheckpointError, match=r"model_1.pt: infos.curriculum.push_level: expected a 1-D tensor"):
        train(cfg, ROBOT, run_dir, real_env, resume=True)
