"""hiwalk-play: the command sequence reaches the robot, metrics and plots come out, the offscreen video with its
panel, the live viewer (and its one line where there is no display), a checkpoint played through its export, and
one-line errors for bad input."""

from __future__ import annotations

import argparse
import contextlib
import os
import shutil
import subprocess
import sys
import time

import numpy as np
import pytest

from hiwalk.eval import play, playback, video
from hiwalk.eval.rollout import make_env
from hiwalk.policy_file import RUNNING_CLOCK_FORMAT
from hiwalk.train import cli as train_cli

from ..deploy.conftest import ROBOT, doctored_policy, policy_path  # noqa: F401 (a fixture)

GAIT_METRICS = ("arm_leg_correlation_left", "arm_leg_correlation_right", "swing_amplitude_deg_left",
                "swing_amplitude_deg_right", "gait_symmetry_index")


def test_a_command_sequence_parses_into_timed_segments():
    segments = play.parse_commands("0.4,0,0@5; 0,0,-0.5@2.5;")
    assert segments == [play.Segment((0.4, 0.0, 0.0), 5.0), play.Segment((0.0, 0.0, -0.5), 2.5)]
    schedule = playback.command_schedule(segments, steps=400, dt=0.02)
    assert np.allclose(schedule[:250], [0.4, 0.0, 0.0])
    assert np.allclose(schedule[250:], [0.0, 0.0, -0.5])  # from 5 s on, and holding after the sequence ends


@pytest.mark.parametrize("text", ["0.4,0@5", "0.4,0,0", "0.4,0,0@0", "a,0,0@1", "0.4,0,0@-1", ";", "nan,0,0@1"])
def test_a_bad_command_sequence_is_refused(text):
    with pytest.raises(argparse.ArgumentTypeError, match="vx,vy,wz@seconds"):
        play.parse_commands(text)


def test_the_robot_gets_the_sequence_and_the_gait_is_scored(policy_path, tmp_path, capsys):  # noqa: F811
    # vy 0.05 is within the deadband the policy was trained with (0.1 m/s): it gets 0, as the deploy sends
    segments = play.parse_commands("0.3,0.05,0@1.5;0,0,0.4@1")
    run = playback.play(policy_path, segments, None, ROBOT)
    report = run.report
    assert run.video_qpos.shape[0] == 63  # 2.5 s at 25 fps (every second policy step), no fall
    assert run.track.command.shape == (63, 3) and np.allclose(run.track.command[-1], [0, 0, 0.4])
    assert np.all(run.track.command[:, 1] == 0)
    assert np.allclose(run.track.time[:3], [0.02, 0.06, 0.10]) and run.track.shoulder_pitch.shape == (63, 2)
    vx_command = report.traces.tracking["vx (m/s)"][1]
    wz_command = report.traces.tracking["yaw rate (rad/s)"][1]
    assert vx_command.size == 125
    assert np.allclose(vx_command[:75], 0.3) and np.allclose(wz_command[75:], 0.4)
    for name in ("fall_rate", "vx_tracking_error", "yaw_rate_tracking_error", *GAIT_METRICS):
        assert name in report.metrics

    assert play.main([str(policy_path), "--commands", "0.3,0,0@2.5", "--output", str(tmp_path / "out")]) == 0
    for name in ("arm_leg.png", "tracking.png", "floors.png"):
        assert (tmp_path / "out" / name).stat().st_size > 1000
    table = capsys.readouterr().out
    assert all(name in table for name in GAIT_METRICS)


@pytest.mark.parametrize(("standing_clock", "phase"), [("holds", 0.0), ("runs", 0.4)])
def test_a_zero_command_is_a_standing_one_for_the_gait_clock(policy_path, tmp_path, monkeypatch,  # noqa: F811
                                                             standing_clock, phase):
    def trained_with(record: dict) -> None:
        if standing_clock == "runs":
            record["format"] = RUNNING_CLOCK_FORMAT
            del record["gait"]["standing_clock"]

    built = []
    monkeypatch.setattr(playback, "make_env", lambda *args, **kwargs: built.append(make_env(*args, **kwargs))
                        or built[-1])
    policy = doctored_policy(policy_path, tmp_path / "p.onnx", trained_with)
    run = playback.play(policy, play.parse_commands("0.3,0,0@0.3;0,0,0@0.4"), None, ROBOT)  # 0.6 + 0.8 cycles
    env = built[0]
    assert run.report.metrics["fall_rate"] == 0.0 and bool(env.commands.standing[0])
    assert env.cfg.gait.standing_clock == standing_clock
    assert float(env._gait_phase[0]) == pytest.approx(phase, abs=1e-4)  # held at the cycle's end, or ran on


def test_a_video_is_rendered_offscreen(policy_path, tmp_path):  # noqa: F811
    # a child process: MuJoCo takes its GL backend at its first import, which this process has done already
    wanted = tmp_path / "walk.mp4"
    result = subprocess.run([sys.executable, "-m", "hiwalk.eval.play", str(policy_path), "--commands",
                             "0.3,0,0@0.4", "--video", str(wanted), "--output", str(tmp_path / "out")],
                            capture_output=True, text=True, timeout=300, env={**os.environ}, check=False)
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "out" / "tracking.png").is_file()
    if "no OpenGL backend" in result.stdout:
        pytest.skip("no GL backend renders on this machine (plots written without a video)")
    if shutil.which("ffmpeg"):
        assert wanted.stat().st_size > 0
        return
    from PIL import Image

    assert "writing" in result.stdout and not wanted.exists()
    with Image.open(wanted.with_suffix(".gif")) as gif:
        assert gif.size == video.VIDEO_SIZE
        assert gif.n_frames == 10  # 0.4 s at 25 fps
        view = np.asarray(gif.convert("RGB"))[:, :video.VIEW_SIZE[0]].astype(int)
    # the visual geometry is drawn: both sides' colours are in the view (the collision boxes are grey)
    for colour in (video.LEFT, video.RIGHT):
        assert (np.abs(view - colour).max(axis=2) < 60).sum() > 200, colour


def test_the_panel_shows_the_command_and_each_arm_against_the_opposite_leg():
    time = np.arange(50) * 0.04
    swing = 0.4 * np.sin(2 * np.pi * time / 0.8)
    track = video.Track(time, np.tile([0.4, 0.0, 0.0], (50, 1)), np.stack([swing, -swing], 1),
                        np.stack([-swing, swing], 1))
    panel = video.side_panel(track, 49)
    assert panel.shape == (video.VIEW_SIZE[1], video.PANEL_WIDTH, 3)
    for colour in (video.LEFT, video.RIGHT):
        assert (panel == colour).all(axis=2).sum() > 100  # an arm trace and a leg trace in each side's colour
    turning = video.Track(time, np.tile([0.0, 0.0, 0.5], (50, 1)), track.shoulder_pitch, track.hip_pitch)
    assert (video.side_panel(turning, 49) != panel).any()
    assert (video.side_panel(track, 10) != panel).any()  # the traces and the clock move on


def test_the_viewer_is_shown_every_step_in_real_time(policy_path, monkeypatch):  # noqa: F811
    import mujoco.viewer

    class Window:  # what launch_passive returns, without a display
        def __init__(self, model, data, **_):
            self.m, self.d, self.cam, self.shown, self.closed = model, data, mujoco.MjvCamera(), [], False

        def lock(self):
            return contextlib.nullcontext()

        def sync(self):
            self.shown.append((self.d.qpos.copy(), time.perf_counter()))

        def is_running(self):
            return not self.closed

        def close(self):
            self.closed = True

    windows = []
    monkeypatch.setattr(mujoco.viewer, "launch_passive", lambda *a, **k: windows.append(Window(*a, **k)) or windows[-1])
    run = playback.play(policy_path, play.parse_commands("0.3,0,0@0.5"), None, ROBOT, watch=True)
    (window,) = windows
    assert len(window.shown) == 25 and window.closed
    assert window.cam.trackbodyid == window.m.body(ROBOT.links.base).id
    # before step k the window shows the state after step k - 1; the video keeps every second step's
    np.testing.assert_allclose(window.shown[23][0], run.video_qpos[11], atol=1e-6)
    assert window.shown[-1][1] - window.shown[0][1] >= 24 * 0.02 - 0.005  # no faster than real time


def test_the_viewer_without_a_display_is_one_line(policy_path, monkeypatch, capsys):  # noqa: F811
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(playback, "play", lambda *a, **k: pytest.fail("ran the policy although nothing can show it"))
    with pytest.raises(SystemExit) as exit_info:
        play.main([str(policy_path), "--viewer"])
    assert exit_info.value.code == 2
    error = capsys.readouterr().err
    assert error == ("hiwalk-play: error: --viewer: no display here (neither DISPLAY nor WAYLAND_DISPLAY is set): "
                     "use --video to render offscreen\n")


def test_a_checkpoint_is_played_through_its_export(tmp_path, capsys, null_training_env):
    settings = ["env.num_envs=4", "runner.num_steps_per_env=4", "runner.max_iterations=1", "runner.logger=csv",
                "algorithm.num_mini_batches=2", "algorithm.num_learning_epochs=1"]
    assert train_cli.main(["--runs-dir", str(tmp_path), "--run-name", "walk",
                           *[arg for setting in settings for arg in ("--set", setting)]]) == 0
    checkpoint = tmp_path / "walk" / "model_0.pt"
    assert play.main([str(checkpoint), "--seconds", "0.5"]) == 0
    assert (tmp_path / "walk" / "model_0_play" / "tracking.png").is_file()
    assert "fall_rate" in capsys.readouterr().out


@pytest.mark.parametrize(("args", "message"), [
    (["--commands", "0.4,0@5"], "--commands: segment '0.4,0@5': expected vx,vy,wz@seconds"),
    (["--commands", "2,0,0@1"], "--commands: lin_vel_x 2 is outside the policy's trained range"),
    (["--video", "walk.avi"], "--video walk.avi: expected a .gif or .mp4"),
    (["--viewer", "--video", "walk.gif"], "argument --video: not allowed with argument --viewer"),
    (["--seconds", "0"], "--seconds: expected a number of seconds > 0"),
    (["MISSING"], "missing.onnx: no such file"),
])
def test_bad_input_is_a_one_line_error(policy_path, tmp_path, capsys, args, message):  # noqa: F811
    argv = [str(tmp_path / "missing.onnx")] if args == ["MISSING"] else [str(policy_path), *args]
    with pytest.raises(SystemExit) as exit_info:
        play.main(argv)
    assert exit_info.value.code == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and message in error
