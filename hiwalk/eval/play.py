"""hiwalk-play: one simulated Hi (nominal model) walks a command sequence under a policy; metrics, plots, video.

    hiwalk-play POLICY [--commands "0.4,0,0@5;0,0,0.5@5"] [--seconds S] [--video out.gif|out.mp4 | --viewer]
                [--output DIR]

Each `vx,vy,wz@seconds` segment (m/s, m/s, rad/s, base frame) holds for its seconds; with --seconds the last
command holds on (or the sequence is cut). Prints the gait metrics of hiwalk-eval, writes its PNG plots to DIR
(default: <policy stem>_play/ beside a policy in a training run, else runs/play/<policy stem>/) and, with --video,
renders the run offscreen (a 640x480 view from a camera following the pelvis beside a panel with the command and
the arm-leg phase, 25 fps): MP4 through ffmpeg when it is installed, otherwise a GIF (Pillow). --viewer instead
shows the run in MuJoCo's interactive viewer as it walks, in real time (where a display exists). POLICY is an
exported .onnx file, or a run's checkpoint (runs/NAME/model_<it>.pt), exported on the fly.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hiwalk.cli_args import OneLineParser, add_verbosity, configure_logging, positive_seconds
from hiwalk.eval.errors import USER_ERRORS, EvalError
from hiwalk.eval.metrics import GAIT_SETTLE_S, gait_metrics_over, tracking_metrics
from hiwalk.eval.report import format_table, write_plots
from hiwalk.eval.rollout import (
    env_config,
    fallback_notice,
    hold_commands,
    load_policy,
    make_env,
    randomization_settings,
    rollout,
)
from hiwalk.eval.trials import EvalReport, Traces, tracking_traces
from hiwalk.eval.video import VIDEO_FPS, Track, VideoError, render_frames, write_video
from hiwalk.eval.viewer import LiveViewer, ViewerError, display_missing
from hiwalk.extras import missing_extra
from hiwalk.outputs import default_output
from hiwalk.policy import command_deadband, zero_within_deadband
from hiwalk.robot import DEFAULT_ROBOT_DIR, Robot, load_robot
from hiwalk.terrain.config import SPEC_HELP, TerrainConfig, terrain_argument

# Nothing above imports MuJoCo (it picks its GL backend when first imported, and main() chooses one first) or
# torch (--help and a usage error stay quick).
if TYPE_CHECKING:
    import mujoco

log = logging.getLogger("hiwalk.eval.play")  # by name: the module also runs as __main__
DEFAULT_COMMANDS = "0.4,0,0@10"
GL_BACKENDS = ("egl", "osmesa")
# each candidate backend is tried in a child process: a failed one cannot be undone in this one
_GL_PROBE = ("import mujoco; m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size=\"1\"/>"
             "</worldbody></mujoco>'); mujoco.Renderer(m, 8, 8).render()")


@dataclass
class PlayRun:
    report: EvalReport
    model: mujoco.MjModel           # the nominal model, for rendering
    base_body: str                  # the body the camera follows
    video_qpos: np.ndarray          # (frames, nq): the state at VIDEO_FPS, up to a fall
    track: Track                    # what the video's panel shows, frame by frame


@dataclass(frozen=True)
class Segment:
    command: tuple[float, float, float]
    seconds: float


def parse_commands(text: str) -> list[Segment]:
    """'0.4,0,0@5;0,0,0.5@5' -> segments; raises argparse.ArgumentTypeError naming the bad segment."""
    segments = []
    for part in (p.strip() for p in text.split(";")):
        if not part:
            continue
        values, at, seconds = part.partition("@")
        try:
            command = tuple(float(v) for v in values.split(","))
            duration = float(seconds)
        except ValueError:
            command, duration = (), math.nan
        if not at or len(command) != 3 or not all(map(math.isfinite, command)) or not duration > 0 \
                or not math.isfinite(duration):
            raise argparse.ArgumentTypeError(f"segment {part!r}: expected vx,vy,wz@seconds (e.g. 0.4,0,0@5)")
        segments.append(Segment(command, duration))  # type: ignore[arg-type]
    if not segments:
        raise argparse.ArgumentTypeError(f"expected vx,vy,wz@seconds segments separated by ';', got {text!r}")
    return segments


def command_schedule(segments: list[Segment], steps: int, dt: float) -> np.ndarray:
    """(steps, 3): the command of each policy step; the last segment holds past the end of the sequence."""
    # boundaries in whole steps: float error cannot move a segment's end by a step
    ends = np.round(np.cumsum([s.seconds for s in segments]) / dt)
    index = np.searchsorted(ends, np.arange(steps), side="right").clip(max=len(segments) - 1)
    return np.asarray([s.command for s in segments], dtype=np.float32)[index]


def check_ranges(segments: list[Segment], trained: dict) -> None:
    """Refuse commands outside the ranges the policy was trained on (it has never seen them)."""
    for segment in segments:
        for value, key in zip(segment.command, ("lin_vel_x", "lin_vel_y", "ang_vel_z"), strict=True):
            low, high = trained.get(key, (value, value))
            if not low <= value <= high:
                raise EvalError(f"--commands: {key} {value:g} is outside the policy's trained range "
                                f"[{low:g}, {high:g}]")


def choose_gl_backend() -> str | None:
    """MUJOCO_GL as set, else the first of egl, osmesa that renders here; None when none does."""
    if os.environ.get("MUJOCO_GL"):
        return os.environ["MUJOCO_GL"]
    for backend in GL_BACKENDS:
        try:
            probe = subprocess.run([sys.executable, "-c", _GL_PROBE], env={**os.environ, "MUJOCO_GL": backend},
                                   capture_output=True, timeout=120, check=False)
        except subprocess.TimeoutExpired:
            continue
        if probe.returncode == 0:
            return backend
    return None


@contextmanager
def onnx_policy(path: Path, robot: Robot) -> Iterator[Path]:
    """The .onnx file itself, or a checkpoint exported (and parity-checked) into a temporary file; EvalError
    (one line, naming the file) when the checkpoint cannot be exported."""
    if path.suffix != ".pt":
        yield path
        return
    from hiwalk.train.checkpoint_export import EXPORT_ERRORS, export_checkpoint, pick_checkpoint  # torch

    with tempfile.TemporaryDirectory(prefix="hiwalk-play-") as directory:
        exported = Path(directory) / f"{path.stem}.onnx"
        try:
            export_checkpoint(path.parent, pick_checkpoint(path.parent, path.name), exported, robot)
        except EXPORT_ERRORS as exc:
            raise EvalError(str(exc)) from None
        yield exported


def parser() -> OneLineParser:
    """hiwalk-play's arguments."""
    p = OneLineParser(prog="hiwalk-play", description=__doc__.split("\n")[0].split(": ", 1)[1],
                      formatter_class=argparse.RawDescriptionHelpFormatter,
                      epilog="\n".join(__doc__.split("\n")[1:]))
    p.add_argument("policy", type=Path, help="an exported .onnx policy or a run's model_<it>.pt")
    p.add_argument("--commands", type=parse_commands, default=parse_commands(DEFAULT_COMMANDS),
                   help=f"vx,vy,wz@seconds segments separated by ';' (default {DEFAULT_COMMANDS})")
    p.add_argument("--seconds", type=positive_seconds, help="run length (default: the sequence's)")
    shown = p.add_mutually_exclusive_group()
    shown.add_argument("--video", type=Path, help="out.gif or out.mp4")
    shown.add_argument("--viewer", action="store_true", help="watch it walk in MuJoCo's viewer (needs a display)")
    p.add_argument("--terrain", type=terrain_argument, metavar="SPEC",
                   help=f"the ground: {SPEC_HELP} (default flat); the robot starts at a tile's centre")
    p.add_argument("--output", type=Path, metavar="DIR", help="where the plots go")
    p.add_argument("--robot", type=Path, default=DEFAULT_ROBOT_DIR, help="robot description directory")
    add_verbosity(p)
    return p


def main(argv: list[str] | None = None) -> int:
    """hiwalk-play: one robot through a command sequence, scored and plotted, with a video or the viewer."""
    p = parser()
    args = p.parse_args(argv)
    configure_logging(args.log_level)
    if args.video is not None and args.video.suffix not in (".gif", ".mp4"):
        p.error(f"--video {args.video}: expected a .gif or .mp4 file name")
    if missing := missing_extra("train"):
        p.exit(2, f"hiwalk-play: error: {missing}\n")
    if args.viewer and (reason := display_missing()):
        p.exit(2, f"hiwalk-play: error: --viewer: {reason}\n")
    backend = choose_gl_backend() if args.video is not None else None
    if args.video is not None and backend is None:
        log.warning(f"hiwalk-play: no OpenGL backend renders here (tried MUJOCO_GL={', '.join(GL_BACKENDS)}): "
              "no video, plots only")
    if backend is not None:
        os.environ["MUJOCO_GL"] = backend
    try:
        robot = load_robot(args.robot)
        with onnx_policy(args.policy, robot) as path:
            run = play(path, args.commands, args.seconds, robot, watch=args.viewer, terrain=args.terrain)
    except (*USER_ERRORS, ViewerError) as exc:
        p.exit(2, f"hiwalk-play: error: {exc}\n")
    report, frames = run.report, []
    if backend is not None:
        try:
            frames = render_frames(run.model, run.video_qpos, run.base_body, run.track)
        except VideoError as exc:
            log.warning(f"hiwalk-play: {exc}")
    output = args.output or default_output(args.policy, "play")
    try:
        written = write_plots(report, output)
        if frames:
            written.append(write_video(frames, args.video))
    except (OSError, subprocess.CalledProcessError) as exc:
        p.exit(2, f"hiwalk-play: error: cannot write the output ({exc})\n")
    log.info(format_table(report))
    if report.details["fell_at_s"] is not None:
        log.info(f"fell at {report.details['fell_at_s']:.2f} s")
    log.info("\n".join(str(path) for path in written))
    return 0


def play(policy_path: Path, segments: list[Segment], seconds: float | None, robot: Robot,
         watch: bool = False, terrain: TerrainConfig | None = None) -> PlayRun:
    """Run the sequence on one robot, on `terrain` (None: the plane); `watch`: in MuJoCo's viewer, in real time."""
    policy = load_policy(policy_path, robot, batch_size=1)
    metadata = policy.metadata
    check_ranges(segments, metadata.commands)
    dt = 1.0 / metadata.policy_rate_hz
    duration = seconds if seconds is not None else sum(s.seconds for s in segments)
    steps = max(1, round(duration / dt))
    # as the deploy sends it: an axis within the trained deadband is zero
    schedule = zero_within_deadband(command_schedule(segments, steps, dt), command_deadband(metadata))
    first = schedule[0].tolist()
    # the env draws the first command (so its first observation holds it) and never redraws
    commands = {**metadata.commands, "lin_vel_x": [first[0]] * 2, "lin_vel_y": [first[1]] * 2,
                "ang_vel_z": [first[2]] * 2, "standing_fraction": 0.0, "resample_interval_s": 2.0 * duration}
    randomization, source = randomization_settings("off", metadata, policy_path)
    if notice := fallback_notice(metadata, policy_path, source):
        log.warning(notice)
    ground = terrain.table() if terrain is not None and terrain.enabled else None
    env = make_env(env_config(metadata, 1, duration, randomization, commands=commands, terrain=ground), robot, seed=0)

    viewer = LiveViewer(dt) if watch else None
    if viewer is not None:
        viewer.open(env.backend.model, robot.links.base)

    commanded = hold_commands(env, lambda k: schedule[k][None])

    def set_command(k: int, alive: np.ndarray) -> None:
        commanded(k, alive)
        if viewer is not None:
            viewer.show(env.backend.read("qpos")[0].numpy())

    try:
        data = rollout(env, policy, steps, before_step=set_command, keep_qpos=True)
    finally:
        if viewer is not None:
            viewer.close()
    moving = np.abs(data.command[:, 0]).max(1) > 0
    rows = np.flatnonzero(data.valid[:, 0] & moving & (data.time >= GAIT_SETTLE_S))
    metrics = {"fall_rate": float(data.fell[0]), **tracking_metrics(data, metadata.cycle_time),
               **gait_metrics_over(data, rows, np.array([0]), min_samples=max(1, round(metadata.cycle_time / dt)))}
    traces = Traces(gait_cycle_s=metadata.cycle_time, gait_time=data.time[rows],
                    shoulder_pitch=data.shoulder_pitch[rows, 0], hip_pitch=data.hip_pitch[rows, 0])
    traces.tracking_time, traces.tracking = tracking_traces(data, 0)
    fell_at = float(data.time[np.argmin(data.valid[:, 0])]) if data.fell[0] else None
    details = {"seconds": steps * dt, "segments": [[*s.command, s.seconds] for s in segments], "fell_at_s": fell_at}
    report = EvalReport(str(policy_path), metrics, details, None, traces)
    stride = max(1, round(metadata.policy_rate_hz / VIDEO_FPS))
    until = int(np.argmin(data.valid[:, 0])) if data.fell[0] else steps
    frames = slice(None, until, stride)
    track = Track(data.time[frames], data.command[frames, 0], data.shoulder_pitch[frames, 0],
                  data.hip_pitch[frames, 0])
    return PlayRun(report, env.backend.model, robot.links.base, data.qpos[frames, 0].astype(np.float64), track)


if __name__ == "__main__":
    sys.exit(main())
