"""An adversarial sweep of every command line: bad flags, values out of range and broken files each end with
one line on stderr naming the flag or file, the usage (2) or refusal (3) exit code, and no traceback; nothing
is silently taken. The command lines run in-process (their main()), so the sweep stays fast."""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import yaml

from hiwalk.deploy import cli as deploy_cli
from hiwalk.deploy import plot
from hiwalk.deploy.gamepad import GAMEPADS
from hiwalk.deploy.telemetry import CYCLES_DIR, EVENTS_FILE, META_FILE
from hiwalk.eval import cli as eval_cli
from hiwalk.eval import play
from hiwalk.mock import cli as mock_cli
from hiwalk.robot import DEFAULT_ROBOT_DIR
from hiwalk.train import cli as train_cli
from hiwalk.train.null_env import null_env_for
from hiwalk.train.runner import CONFIG_FILE

POLICY = Path(__file__).resolve().parents[1] / "policies" / "hi_lstm.onnx"
TRAIN = ["--eager", "--max-iterations", "1"]  # a training that wrongly starts is one iteration on the null env
TINY = ["env.num_envs=4", "runner.num_steps_per_env=8", "runner.max_iterations=1", "runner.save_interval=1",
        "algorithm.num_mini_batches=2", "algorithm.num_learning_epochs=1", "runner.logger=csv"]


@pytest.fixture(autouse=True)
def null_training_env(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(train_cli, "_make_env", lambda cfg, robot, seed, compiled: null_env_for(cfg, robot, seed))


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A deploy run folder (a session that ends in PASSIVE) and a one-iteration training run, to break copies of."""
    root = tmp_path_factory.mktemp("bad-input")
    code = deploy_cli.main(["--policy", str(POLICY), "--mock", "--lockstep", "--can", "bad-input-vcan0",
                            "--runs", str(root / "deploy"), "--passive-time", "manual", "--duration", "0.1"])
    assert code == 0
    [run] = (root / "deploy").iterdir()
    run.rename(root / "run")
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(train_cli, "_make_env", lambda cfg, robot, seed, compiled: null_env_for(cfg, robot, seed))
        assert train_cli.main(["--runs-dir", str(root), "--run-name", "train", "--eager",
                               *[a for s in TINY for a in ("--set", s)]]) == 0
    return root


def copy(files: Path, name: str, tmp_path: Path) -> Path:
    target = tmp_path / name
    shutil.copytree(files / name, target)
    return target


def cut(path: Path, keep: float = 0.5) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])


def edit_meta(folder: Path, change: Callable[[dict], None]) -> None:
    meta = json.loads((folder / META_FILE).read_text())
    change(meta)
    (folder / META_FILE).write_text(json.dumps(meta))


def first_chunk(folder: Path) -> Path:
    return sorted((folder / CYCLES_DIR).glob("*.npz"))[0]


def first_of_two_chunks(folder: Path) -> Path:
    """The first chunk, with a copy of it after it: a cut last one is a crash's, skipped (test_crashed_runs)."""
    first = first_chunk(folder)
    shutil.copy(first, first.with_name("999999.npz"))
    return first


# A cut record followed by a whole one: not what a crash leaves (a crash cuts the last), refused.
CUT_THEN_WHOLE = '{"t": 1.0, "ki\n{"t": 2.0, "kind": "transition"}\n'


def edit_chunk(folder: Path, change: Callable[[dict], None]) -> None:
    path = first_chunk(folder)
    fields = dict(np.load(path))
    change(fields)
    np.savez(path, **fields)


def robot_copy(tmp_path: Path, change: Callable[[str], str]) -> Path:
    target = tmp_path / "robot"
    shutil.copytree(DEFAULT_ROBOT_DIR, target)
    (target / "robot.yaml").write_text(change((target / "robot.yaml").read_text()))
    return target


def script(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


ENDS = ["--passive-time", "manual", "--duration", "0.1"]  # a session that wrongly starts ends (and fails the case)


def deploy(*args: str) -> Callable[[Path, Path], tuple[Callable, list[str]]]:
    return lambda files, tmp: (deploy_cli.main, ["--policy", str(POLICY), "--mock", "--lockstep",
                                                 "--runs", str(tmp / "runs"), *ENDS, *args])


def mock(*args: str) -> Callable[[Path, Path], tuple[Callable, list[str]]]:
    """hiwalk-mock; one that wrongly starts waits 0.2 s for a host that never speaks and fails the case."""
    return lambda files, tmp: (mock_cli.main, ["--interface", "udp_multicast", "--can", "43113", "--seconds", "0.2",
                                               *args])


# (case, build(files, tmp_path) -> (main, argv), exit code, what the one line must name)
CASES: list[tuple[str, Callable, int, str]] = [
    # hiwalk-deploy: flags
    ("deploy --duration inf", deploy("--duration", "inf"), 2, "--duration"),
    ("deploy --duration nan", deploy("--duration", "nan"), 2, "--duration"),
    ("deploy --duration -1", deploy("--duration", "-1"), 2, "--duration"),
    ("deploy --max-tilt 100", deploy("--max-tilt", "100"), 2, "--max-tilt"),
    ("deploy --max-tilt 0", deploy("--max-tilt", "0"), 2, "--max-tilt"),
    ("deploy --passive-time inf", deploy("--passive-time", "inf"), 2, "--passive-time"),
    ("deploy --rest-time -1", deploy("--rest-time", "-1"), 2, "--rest-time"),
    ("deploy --stand-time soon", deploy("--stand-time", "soon"), 2, "--stand-time"),
    ("deploy --interface bogus", deploy("--interface", "bogus"), 2, "--interface"),
    ("deploy unknown flag", deploy("--bogus"), 2, "--bogus"),
    ("deploy --can a,b", deploy("--can", "a,b"), 2, "expected 4 channels"),
    ("deploy --command 0.3,0", deploy("--command", "0.3,0"), 2, "--command"),
    ("deploy --command inf,0,0", deploy("--command", "inf,0,0"), 2, "--command"),
    ("deploy --runs is a file", lambda f, t: deploy("--runs", str(script(t, "file", "")))(f, t), 2, "--runs"),
    # hiwalk-deploy: command scripts
    ("script vx: true", lambda f, t: deploy("--command", str(script(
        t, "s.yaml", "- {time: 0, vx: true, vy: 0, wz: 0}\n")))(f, t), 2, "s.yaml: row 1"),
    ("script vx: '0.3'", lambda f, t: deploy("--command", str(script(
        t, "s.yaml", "- {time: 0, vx: '0.3', vy: 0, wz: 0}\n")))(f, t), 2, "s.yaml: row 1"),
    ("script cut short", lambda f, t: deploy("--command", str(script(
        t, "s.yaml", "- {time: 0, vx: 0.3, vy: 0, wz: 0}\n- {time: 2, vx: 0.")))(f, t), 2, "s.yaml"),
    ("script binary", lambda f, t: deploy("--command", str(script(t, "s.yaml", "")))(f, t), 2, "s.yaml"),
    ("script csv nan", lambda f, t: deploy("--command", str(script(
        t, "s.csv", "time,vx,vy,wz\n0,nan,0,0\n")))(f, t), 2, "s.csv: row 2"),
    ("script end row not last", lambda f, t: deploy("--command", str(script(
        t, "s.yaml", "- {time: 1}\n- {time: 2, vx: 0, vy: 0, wz: 0}\n")))(f, t), 2, "s.yaml: row 1"),
    # hiwalk-deploy: the gamepad (no pad, a broken mapping or recorded stream)
    ("gamepad no device", lambda f, t: deploy("--command", "gamepad", "--gamepad", str(t / "event99"))(f, t), 2,
     "event99: cannot open it"),
    ("gamepad mapping unknown", deploy("--command", "gamepad", "--gamepad-mapping", "ps5"), 2,
     "--gamepad-mapping ps5: neither a shipped mapping"),
    ("gamepad mapping field", lambda f, t: deploy("--command", "gamepad", "--gamepad-mapping", str(script(
        t, "pad.yaml", (GAMEPADS / "xbox.yaml").read_text().replace("dead_zone: 0.1", "dead_zone: 2"))))(f, t), 2,
     "pad.yaml: dead_zone"),
    ("gamepad stream cut short", lambda f, t: deploy("--command", "gamepad", "--gamepad", str(script(
        t, "pad.jsonl", '{"t": 0, "kind": "pad", "events": [[0, "BTN_TL", ')))(f, t), 2, "pad.jsonl: line 1"),
    # hiwalk-deploy: files that are refused (3)
    ("deploy policy missing", lambda f, t: (deploy_cli.main, ["--policy", str(t / "none.onnx"), "--mock",
                                                            "--lockstep", "--runs", str(t), *ENDS]), 3, "none.onnx"),
    ("deploy policy garbage", lambda f, t: (deploy_cli.main, ["--policy", str(script(t, "x.onnx", "not onnx")),
                                                            "--mock", "--lockstep", "--runs", str(t), *ENDS]), 3,
     "x.onnx"),
    ("deploy policy cut short", lambda f, t: (deploy_cli.main, [
        "--policy", str(_cut_copy(POLICY, t)), "--mock", "--lockstep", "--runs", str(t), *ENDS]), 3, "cut.onnx"),
    ("robot.yaml missing", deploy("--robot", "/nonexistent"), 3, "robot.yaml"),
    ("robot.yaml cut short", lambda f, t: deploy("--robot", str(robot_copy(
        t, lambda text: text[: len(text) // 2])))(f, t), 3, "robot.yaml"),
    ("robot.yaml rest_pose out of range", lambda f, t: deploy("--robot", str(robot_copy(
        t, lambda text: text.replace("l_knee: 1.2", "l_knee: 3.0"))))(f, t), 3, "rest_pose.l_knee"),
    ("robot.yaml rest_pose unknown joint", lambda f, t: deploy("--robot", str(robot_copy(
        t, lambda text: text.replace("l_knee: 1.2", "l_kneee: 1.2"))))(f, t), 3, "rest_pose"),
    ("robot.yaml stance_balance gain quoted", lambda f, t: deploy("--robot", str(robot_copy(
        t, lambda text: text.replace("k_angle: 0.5", "k_angle: '0.5'"))))(f, t), 3, "stance_balance.k_angle"),
    ("robot.yaml kp true", lambda f, t: deploy("--robot", str(robot_copy(
        t, lambda text: text.replace("kp: 60.0", "kp: true", 1))))(f, t), 3, "kp"),
    # hiwalk-mock
    ("mock --seconds -1", mock("--seconds", "-1"), 2, "--seconds"),
    ("mock --seconds 0", mock("--seconds", "0"), 2, "--seconds"),
    ("mock --seconds nan", mock("--seconds", "nan"), 2, "--seconds"),
    ("mock --seconds inf", mock("--seconds", "inf"), 2, "--seconds"),
    ("mock --physics-dt 10", mock("--physics-dt", "10"), 2, "--physics-dt"),
    ("mock --physics-dt 0", mock("--physics-dt", "0"), 2, "--physics-dt"),
    ("mock --physics-dt nan", mock("--physics-dt", "nan"), 2, "--physics-dt"),
    ("mock --imu-rate 0", mock("--imu-rate", "0"), 2, "--imu-rate"),
    ("mock --imu-rate -5", mock("--imu-rate", "-5"), 2, "--imu-rate"),
    ("mock --imu-rate 1e9", mock("--imu-rate", "1e9"), 2, "--imu-rate"),
    ("mock --initial sitting", mock("--initial", "sitting"), 2, "--initial"),
    ("mock --robot missing", mock("--robot", "/nonexistent"), 2, "robot.yaml"),
    ("mock without --can", lambda f, t: (mock_cli.main, []), 2, "--can"),
    # hiwalk-plot
    ("plot no folder", lambda f, t: (plot.main, [str(t / "none")]), 2, "none"),
    ("plot meta cut short", lambda f, t: (plot.main, [str(_broken(f, t, lambda r: cut(r / META_FILE)))]), 2,
     META_FILE),
    ("plot meta a list", lambda f, t: (plot.main, [str(_broken(f, t, lambda r: (r / META_FILE).write_text(
        "[1, 2]")))]), 2, META_FILE),
    ("plot meta without joint_names", lambda f, t: (plot.main, [str(_broken(f, t, lambda r: edit_meta(
        r, lambda m: m.pop("joint_names"))))]), 2, "joint_names"),
    ("plot meta joint_names short", lambda f, t: (plot.main, [str(_broken(f, t, lambda r: edit_meta(
        r, lambda m: m.update(joint_names=m["joint_names"][:3]))))]), 2, "policy_joint_names"),
    ("plot meta max_tilt a string", lambda f, t: (plot.main, [str(_broken(f, t, lambda r: edit_meta(
        r, lambda m: m["safety"].update(max_tilt_rad="high"))))]), 2, "max_tilt_rad"),
    ("plot meta states a number", lambda f, t: (plot.main, [str(_broken(f, t, lambda r: edit_meta(
        r, lambda m: m.update(states=5))))]), 2, "states"),
    ("plot cycle chunk cut short (not the last)", lambda f, t: (plot.main, [str(_broken(f, t, lambda r: cut(
        first_of_two_chunks(r))))]), 2, ".npz"),
    ("plot cycle chunk not a zip", lambda f, t: (plot.main, [str(_broken(f, t, lambda r: first_chunk(
        r).write_text("junk")))]), 2, ".npz"),
    ("plot cycle field too narrow", lambda f, t: (plot.main, [str(_broken(f, t, lambda r: edit_chunk(
        r, lambda c: c.update(position=c["position"][:, :3]))))]), 2, "position"),
    ("plot cycle field missing", lambda f, t: (plot.main, [str(_broken(f, t, lambda r: edit_chunk(
        r, lambda c: c.pop("tilt"))))]), 2, "tilt"),
    ("plot cycle rows differ", lambda f, t: (plot.main, [str(_broken(f, t, lambda r: edit_chunk(
        r, lambda c: c.update(time=c["time"][:2]))))]), 2, ".npz"),
    ("plot state index out of range", lambda f, t: (plot.main, [str(_broken(f, t, lambda r: edit_chunk(
        r, lambda c: c.update(state=c["state"] + 50))))]), 2, "state"),
    ("plot events cut line (not the last)", lambda f, t: (plot.main, [str(_broken(
        f, t, lambda r: (r / EVENTS_FILE).write_text((r / EVENTS_FILE).read_text() + CUT_THEN_WHOLE)))]), 2,
     EVENTS_FILE),
    ("plot events not objects", lambda f, t: (plot.main, [str(_broken(f, t, lambda r: (r / EVENTS_FILE).write_text(
        "[1, 2]\n")))]), 2, EVENTS_FILE),
    # hiwalk-eval
    ("eval --run meta cut short", lambda f, t: (eval_cli.main, ["--run", str(_broken(f, t, lambda r: cut(
        r / META_FILE)))]), 2, META_FILE),
    ("eval --run chunk cut short (not the last)", lambda f, t: (eval_cli.main, ["--run", str(_broken(
        f, t, lambda r: cut(first_of_two_chunks(r))))]), 2, ".npz"),
    ("eval --run events cut line (not the last)", lambda f, t: (eval_cli.main, ["--run", str(_broken(
        f, t, lambda r: (r / EVENTS_FILE).write_text(CUT_THEN_WHOLE)))]), 2, EVENTS_FILE),
    ("eval --run position too narrow", lambda f, t: (eval_cli.main, ["--run", str(_broken(
        f, t, lambda r: edit_chunk(r, lambda c: c.update(position=c["position"][:, :3]))))]), 2, "run"),
    ("eval --episodes 0", lambda f, t: (eval_cli.main, [str(POLICY), "--episodes", "0"]), 2, "--episodes"),
    ("eval --seconds nan", lambda f, t: (eval_cli.main, [str(POLICY), "--seconds", "nan"]), 2, "--seconds"),
    ("eval --push-speed inf", lambda f, t: (eval_cli.main, [str(POLICY), "--push-speed", "inf"]), 2,
     "--push-speed"),
    ("eval policy missing", lambda f, t: (eval_cli.main, [str(t / "none.onnx")]), 2, "none.onnx"),
    ("eval policy garbage", lambda f, t: (eval_cli.main, [str(script(t, "x.onnx", "not onnx"))]), 2, "x.onnx"),
    ("eval neither policy nor run", lambda f, t: (eval_cli.main, []), 2, "POLICY"),
    # hiwalk-play
    ("play policy missing", lambda f, t: (play.main, [str(t / "none.onnx")]), 2, "none.onnx"),
    ("play --commands bad", lambda f, t: (play.main, [str(POLICY), "--commands", "0.4,0@5"]), 2, "--commands"),
    ("play --seconds inf", lambda f, t: (play.main, [str(POLICY), "--seconds", "inf"]), 2, "--seconds"),
    ("play --video avi", lambda f, t: (play.main, [str(POLICY), "--video", "out.avi"]), 2, "--video"),
    ("play checkpoint garbage", lambda f, t: (play.main, [str(_garbage_checkpoint(f, t))]), 2, "model_1.pt"),
    # hiwalk-export
    ("export run missing", lambda f, t: (train_cli.export_main, [str(t / "none")]), 2, "none"),
    ("export --checkpoint missing", lambda f, t: (train_cli.export_main, [
        str(copy(f, "train", t)), "--checkpoint", "model_9.pt"]), 2, "--checkpoint"),
    ("export config cut short", lambda f, t: (train_cli.export_main, [str(_cut_config(f, t))]), 2, CONFIG_FILE),
    ("export checkpoint garbage", lambda f, t: (train_cli.export_main, [
        str(_garbage_checkpoint(f, t).parent)]), 2, "model_1.pt"),
    ("export checkpoint cut short", lambda f, t: (train_cli.export_main, [
        str(_cut_checkpoint(f, t).parent)]), 2, "model_1.pt"),
    # hiwalk-train
    ("train --max-iterations -1", lambda f, t: (train_cli.main, [
        *TRAIN, "--runs-dir", str(t), "--max-iterations", "-1"]), 2, "--max-iterations"),
    ("train --torch-threads -1", lambda f, t: (train_cli.main, [
        *TRAIN, "--runs-dir", str(t), "--torch-threads", "-1"]), 2, "--torch-threads"),
    ("train --set num_envs true", lambda f, t: (train_cli.main, [*TRAIN, "--runs-dir", str(t), "--set",
                                                                 "env.num_envs=true"]), 2, "env.num_envs"),
    ("train --resume config cut short", lambda f, t: (train_cli.main, [
        *TRAIN, "--runs-dir", str(_cut_config(f, t).parent), "--run-name", "train", "--resume"]), 2, CONFIG_FILE),
    ("train --resume config not yaml", lambda f, t: (train_cli.main, [
        *TRAIN, "--runs-dir", str(_config_text(f, t, "runner: [1, 2\n").parent), "--run-name", "train", "--resume"]), 2,
     CONFIG_FILE),
]


def _broken(files: Path, tmp_path: Path, breaking: Callable[[Path], object]) -> Path:
    folder = copy(files, "run", tmp_path)
    breaking(folder)
    return folder


def _cut_copy(source: Path, tmp_path: Path) -> Path:
    target = tmp_path / "cut.onnx"
    target.write_bytes(source.read_bytes()[: source.stat().st_size // 2])
    return target


def _cut_config(files: Path, tmp_path: Path) -> Path:
    """A training run whose config.yaml lost its second half at a line boundary: valid YAML, settings missing."""
    run = copy(files, "train", tmp_path)
    lines = (run / CONFIG_FILE).read_text().splitlines(keepends=True)
    (run / CONFIG_FILE).write_text("".join(lines[: len(lines) // 2]))
    return run


def _config_text(files: Path, tmp_path: Path, text: str) -> Path:
    run = copy(files, "train", tmp_path)
    (run / CONFIG_FILE).write_text(text)
    return run


def _garbage_checkpoint(files: Path, tmp_path: Path) -> Path:
    run = copy(files, "train", tmp_path)
    for old in run.glob("model_*.pt"):
        old.unlink()
    (run / "model_1.pt").write_bytes(b"not a checkpoint")
    return run / "model_1.pt"


def _cut_checkpoint(files: Path, tmp_path: Path) -> Path:
    run = copy(files, "train", tmp_path)
    [checkpoint] = run.glob("model_*.pt")
    cut(checkpoint)
    return checkpoint.rename(run / "model_1.pt")


def run_main(main: Callable[[list[str]], int], argv: list[str]) -> int:
    try:
        return main(argv)
    except SystemExit as exc:  # argparse and parser.exit
        return exc.code if isinstance(exc.code, int) else 1


@pytest.mark.parametrize(("build", "code", "names"), [case[1:] for case in CASES], ids=[c[0] for c in CASES])
def test_bad_input_is_one_line_naming_it_and_its_exit_code(files, tmp_path, capsys, build, code, names):
    main, argv = build(files, tmp_path)
    capsys.readouterr()
    assert run_main(main, argv) == code
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert names in lines[0]


def test_a_cut_config_is_refused_on_resume_and_left_as_it_was(files, tmp_path, capsys):
    run = _cut_config(files, tmp_path)
    before = (run / CONFIG_FILE).read_bytes()
    assert run_main(train_cli.main, ["--runs-dir", str(run.parent), "--run-name", "train", "--resume"]) == 2
    assert (run / CONFIG_FILE).read_bytes() == before
    assert yaml.safe_load(before)  # still the valid YAML it was: refused for its missing settings
