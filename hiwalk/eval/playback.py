"""hiwalk-play's run: one simulated Hi (the nominal model) through a command sequence under a policy, scored
like hiwalk-eval, with what its video and MuJoCo's viewer show."""

from __future__ import annotations

import logging
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hiwalk.eval.errors import EvalError
from hiwalk.eval.metrics import gait_metrics_over, tracking_metrics
from hiwalk.eval.rollout import (
    env_config,
    hold_commands,
    load_policy,
    make_env,
    randomization_for,
    rollout,
)
from hiwalk.eval.segments import Segment
from hiwalk.eval.settings import GAIT_SETTLE_S
from hiwalk.eval.trials import EvalReport, Traces, tracking_traces
from hiwalk.eval.video import VIDEO_FPS, Track
from hiwalk.eval.viewer import LiveViewer
from hiwalk.policy import command_deadband, zero_within_deadband
from hiwalk.robot import Robot
from hiwalk.terrain.config import TerrainConfig

if TYPE_CHECKING:
    import mujoco

log = logging.getLogger("hiwalk.eval.play")


@dataclass
class PlayRun:
    report: EvalReport
    model: mujoco.MjModel           # the nominal model, for rendering
    base_body: str                  # the body the camera follows
    video_qpos: np.ndarray          # (frames, nq): the state at VIDEO_FPS, up to a fall
    track: Track                    # what the video's panel shows, frame by frame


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
    randomization, _ = randomization_for("off", metadata, policy_path, log)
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
