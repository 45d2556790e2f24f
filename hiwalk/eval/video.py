"""hiwalk-play's video: the run seen by a camera that follows the pelvis, beside a panel with the command and the
arm-leg phase, written as MP4 (ffmpeg) or GIF (Pillow).

The panel plots each shoulder's pitch against the opposite hip's over the last two seconds, with their running
correlation (`metrics.arm_leg_correlation`'s r: +1 is the human pattern, the arm swinging forward with the
opposite leg), in the colours visuals.yaml gives the two sides.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hiwalk.eval.metrics import correlation

if TYPE_CHECKING:
    import mujoco
    from PIL import ImageDraw, ImageFont

VIEW_SIZE = (640, 480)      # width, height of the 3-D view
PANEL_WIDTH = 320
VIDEO_SIZE = (VIEW_SIZE[0] + PANEL_WIDTH, VIEW_SIZE[1])
VIDEO_FPS = 25
# a three-quarter view from the front right, far enough back to keep the feet and the head in the frame
CAMERA_DISTANCE, CAMERA_ELEVATION, CAMERA_AZIMUTH = 1.9, -12.0, 140.0
WINDOW_S = 2.0              # the panel's trace window
TRACE_DEG = 60.0            # the traces' half height
LEFT, RIGHT = (230, 115, 51), (51, 128, 230)   # visuals.yaml's left and right colours
SIDE_COLOURS = (LEFT, RIGHT)
INK, FAINT, PAPER = (235, 235, 240), (120, 125, 135), (24, 27, 33)


class VideoError(RuntimeError):
    """The video cannot be made here; the message is one line."""


@dataclass(frozen=True)
class Track:
    """What the panel shows, one row per video frame."""

    time: np.ndarray            # (F,) s
    command: np.ndarray         # (F, 3) vx, vy (m/s), wz (rad/s)
    shoulder_pitch: np.ndarray  # (F, 2) rad, (left, right)
    hip_pitch: np.ndarray       # (F, 2) rad, (left, right)


def follow_camera(model: mujoco.MjModel, body: str) -> mujoco.MjvCamera:
    """The camera of the video and the viewer: tracking `body` from the front right."""
    import mujoco

    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
    camera.trackbodyid = model.body(body).id
    camera.distance, camera.elevation, camera.azimuth = CAMERA_DISTANCE, CAMERA_ELEVATION, CAMERA_AZIMUTH
    return camera


def render_frames(model: mujoco.MjModel, qpos: np.ndarray, base_body: str, track: Track) -> list[np.ndarray]:
    """One RGB frame per row of qpos: the view beside its panel."""
    import mujoco

    width, height = VIEW_SIZE
    data = mujoco.MjData(model)
    camera = follow_camera(model, base_body)
    try:
        renderer = mujoco.Renderer(model, height, width)
    except Exception as exc:  # each GL backend fails its own way (ImportError, GL errors, FatalError)
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise VideoError(f"no video: MUJOCO_GL={os.environ.get('MUJOCO_GL', '')} does not render ({reason})") \
            from None
    frames = []
    with renderer:
        for k, row in enumerate(qpos):
            data.qpos[:] = row
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera)
            frames.append(np.hstack([renderer.render(), side_panel(track, k)]))
    return frames


def side_panel(track: Track, k: int) -> np.ndarray:
    """(height, PANEL_WIDTH, 3): the time, the command of frame k, and the arm-leg traces up to it."""
    from PIL import Image, ImageDraw

    panel = Image.new("RGB", (PANEL_WIDTH, VIEW_SIZE[1]), PAPER)
    draw = ImageDraw.Draw(panel)
    big, small = _font(18), _font(13)
    vx, vy, wz = track.command[k]
    draw.text((16, 12), f"t = {track.time[k]:5.2f} s", font=big, fill=INK)
    draw.text((16, 44), "command", font=small, fill=FAINT)
    for row, text in enumerate((f"vx {vx:+.2f} m/s", f"vy {vy:+.2f} m/s", f"wz {wz:+.2f} rad/s")):
        draw.text((16, 62 + 22 * row), text, font=big, fill=INK)
    draw.text((16, 140), "arm-leg phase: shoulder vs opposite hip pitch", font=small, fill=FAINT)
    shown = slice(int(np.searchsorted(track.time, track.time[k] - WINDOW_S)), k + 1)
    for row, (arm, leg, name) in enumerate(((0, 1, "left arm / right leg"), (1, 0, "right arm / left leg"))):
        top = 164 + 150 * row
        arm_trace, leg_trace = track.shoulder_pitch[shown, arm], track.hip_pitch[shown, leg]
        r = correlation(arm_trace, leg_trace) if len(arm_trace) > 2 else float("nan")
        draw.text((16, top), f"{name}   r = {r:+.2f}", font=small, fill=INK)
        box = (16, top + 20, PANEL_WIDTH - 16, top + 130)
        draw.rectangle(box, outline=FAINT)
        times = track.time[shown]
        _trace(draw, box, times, track.time[k], leg_trace, SIDE_COLOURS[leg], 1)
        _trace(draw, box, times, track.time[k], arm_trace, SIDE_COLOURS[arm], 3)
    draw.text((16, VIEW_SIZE[1] - 24), f"thick: arm   thin: leg   (last {WINDOW_S:g} s, +-{TRACE_DEG:g} deg)",
              font=small, fill=FAINT)
    return np.asarray(panel)


@cache
def _font(size: int) -> ImageFont.FreeTypeFont:
    from PIL import ImageFont

    return ImageFont.load_default(size=size)


def _trace(draw: ImageDraw.ImageDraw, box: tuple[int, int, int, int], times: np.ndarray, now: float,
           angle: np.ndarray, colour: tuple[int, int, int], width: int) -> None:
    """A trace of angles (rad) in the box: the last WINDOW_S seconds ending at `now`, +-TRACE_DEG high."""
    if len(times) < 2:
        return
    left, top, right, bottom = box
    x = right - (now - times) / WINDOW_S * (right - left)
    y = (top + bottom) / 2 - np.clip(np.degrees(angle) / TRACE_DEG, -1, 1) * (bottom - top) / 2
    draw.line(list(zip(x.tolist(), y.tolist(), strict=True)), fill=colour, width=width)


def write_video(frames: list[np.ndarray], path: Path) -> Path:
    """MP4 through ffmpeg when asked for and installed, else a GIF beside it; returns the file written."""
    ffmpeg = shutil.which("ffmpeg")
    if path.suffix == ".mp4" and ffmpeg:
        height, width = frames[0].shape[:2]
        subprocess.run([ffmpeg, "-loglevel", "error", "-y", "-f", "rawvideo", "-pix_fmt", "rgb24",
                        "-s", f"{width}x{height}", "-r", str(VIDEO_FPS), "-i", "-", "-pix_fmt", "yuv420p",
                        str(path)], input=np.stack(frames).tobytes(), check=True)
        return path
    from PIL import Image

    gif = path.with_suffix(".gif")
    if path.suffix != ".gif":
        print(f"hiwalk-play: no MP4 writer (ffmpeg) here: writing {gif} instead")
    images = [Image.fromarray(frame) for frame in frames]
    images[0].save(gif, save_all=True, append_images=images[1:], duration=round(1000 / VIDEO_FPS), loop=0)
    return gif
