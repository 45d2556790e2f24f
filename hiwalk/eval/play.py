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
import os
import subprocess
import sys
from pathlib import Path

from hiwalk.cli_args import (
    OneLineParser,
    add_robot_option,
    add_verbosity,
    has_extra,
    parse_command_line,
    positive_seconds,
)
from hiwalk.eval.errors import user_errors
from hiwalk.eval.segments import Segment, parse_commands
from hiwalk.outputs import default_output
from hiwalk.terrain.option import SPEC_HELP, terrain_option

# MuJoCo, torch and the policy load in main(), after the arguments (and after MUJOCO_GL is chosen: MuJoCo picks
# its GL backend when first imported): --help and a usage error stay quick.
__all__ = ["Segment", "main", "parse_commands", "parser"]

log = logging.getLogger("hiwalk.eval.play")  # by name: the module also runs as __main__
DEFAULT_COMMANDS = "0.4,0,0@10"
GL_BACKENDS = ("egl", "osmesa")
# each candidate backend is tried in a child process: a failed one cannot be undone in this one
_GL_PROBE = ("import mujoco; m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size=\"1\"/>"
             "</worldbody></mujoco>'); mujoco.Renderer(m, 8, 8).render()")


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
    p.add_argument("--terrain", type=terrain_option, metavar="SPEC",
                   help=f"the ground: {SPEC_HELP} (default flat); the robot starts at a tile's centre")
    p.add_argument("--output", type=Path, metavar="DIR", help="where the plots go")
    add_robot_option(p)
    return add_verbosity(p)


def main(argv: list[str] | None = None) -> int:
    """hiwalk-play: one robot through a command sequence, scored and plotted, with a video or the viewer."""
    p = parser()
    args = parse_command_line(p, argv)
    if args.video is not None and args.video.suffix not in (".gif", ".mp4"):
        p.error(f"--video {args.video}: expected a .gif or .mp4 file name")
    if not has_extra(p, "train"):
        p.exit(2)
    from hiwalk.eval.viewer import ViewerError, display_missing

    if args.viewer and (reason := display_missing()):
        p.exit(2, f"hiwalk-play: error: --viewer: {reason}\n")
    backend = choose_gl_backend() if args.video is not None else None
    if args.video is not None and backend is None:
        log.warning(f"hiwalk-play: no OpenGL backend renders here (tried MUJOCO_GL={', '.join(GL_BACKENDS)}): "
              "no video, plots only")
    if backend is not None:
        os.environ["MUJOCO_GL"] = backend
    from hiwalk.eval.playback import onnx_policy, play
    from hiwalk.eval.report import format_table, write_plots
    from hiwalk.eval.video import VideoError, render_frames, write_video
    from hiwalk.robot import load_robot

    try:
        robot = load_robot(args.robot)
        with onnx_policy(args.policy, robot) as path:
            run = play(path, args.commands, args.seconds, robot, watch=args.viewer, terrain=args.terrain)
    except (*user_errors(), ViewerError) as exc:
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


if __name__ == "__main__":
    sys.exit(main())
