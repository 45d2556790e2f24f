"""Run folders as a fit needs them: the cycles of a hung robot's excitation (hiwalk-deploy --excite), each
cycle's sent targets and measured positions and velocities, from a little before the excitation to its end; or
the walking cycles of any other run, with what a real robot's log holds beside them (the motors' torques, the
IMU's orientation and angular velocity).

Read with hiwalk.deploy.telemetry's reader; a folder that is not such a run is refused in one line naming it
(RunError). No MuJoCo here: a run is checked before anything heavy loads.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hiwalk.deploy.telemetry import RunFolderError, read_meta, read_run
from hiwalk.robot import Robot

LEAD_S = 0.5  # standing still before the excitation: the fit starts at rest there


class RunError(ValueError):
    """A run folder a fit cannot use; the message names it."""


@dataclass(frozen=True)
class Segment:
    """One run's fitted stretch: times (s, the log's clock) and per joint (model order) what was sent and
    measured; the robot at rest at the first row."""

    name: str
    times: np.ndarray  # (k,)
    targets: np.ndarray  # (k, n) the PD targets sent after the safety filter
    positions: np.ndarray  # (k, n)
    velocities: np.ndarray  # (k, n)
    description_hash: str

    def window(self, seconds: float | None) -> Segment:
        """The first `seconds` of it (all of it with None)."""
        if seconds is None:
            return self
        keep = self.times <= self.times[0] + seconds
        return Segment(self.name, self.times[keep], self.targets[keep], self.positions[keep],
                       self.velocities[keep], self.description_hash)


@dataclass(frozen=True)
class WalkingLog:
    """One walking run's cycles in the WALK state (times on the log's clock, joints in model order)."""

    name: str
    times: np.ndarray  # (k,)
    targets: np.ndarray  # (k, n) sent after the safety filter
    positions: np.ndarray  # (k, n)
    velocities: np.ndarray  # (k, n)
    torques: np.ndarray  # (k, n) the motors' own torque readings (joint space)
    quaternions: np.ndarray  # (k, 4) the IMU link's orientation, w x y z
    gyros: np.ndarray  # (k, 3) rad/s, IMU frame
    description_hash: str

    def window(self, seconds: float | None) -> WalkingLog:
        """The first `seconds` of it (all of it with None)."""
        if seconds is None:
            return self
        keep = self.times <= self.times[0] + seconds
        return WalkingLog(self.name, *(getattr(self, f)[keep] for f in _WALKING_ARRAYS), self.description_hash)


_WALKING_ARRAYS = ("times", "targets", "positions", "velocities", "torques", "quaternions", "gyros")
_WALKING_COLUMNS = ("time", "target", "position", "velocity", "torque", "imu_quaternion", "imu_gyro")


def is_excitation(folder: str | Path) -> bool:
    """Whether a run folder holds an excitation (hiwalk-deploy --excite); RunError when it is no run folder."""
    try:
        return bool(read_meta(Path(folder)).get("excitation"))
    except RunFolderError as exc:
        raise RunError(str(exc)) from None


def _read_for(folder: Path, robot: Robot) -> tuple[dict, dict]:
    """A run folder's meta.json and cycles, refused in one line unless recorded with `robot`'s joints."""
    try:
        meta, cycles, _ = read_run(folder)
    except RunFolderError as exc:
        raise RunError(str(exc)) from None
    if meta.get("joint_names") != list(robot.joint_names):
        raise RunError(f"{folder}: joint_names differ from robot.yaml's (another robot description)")
    return meta, cycles


def read_walking(folder: str | Path, robot: Robot) -> WalkingLog:
    """The WALK cycles of one walking run; refused in one line when a column the fit needs is missing."""
    folder = Path(folder)
    meta, cycles = _read_for(folder, robot)
    if meta.get("options", {}).get("mock") and meta.get("mock_initial") == "hanging":
        raise RunError(f"{folder}: a walking run of the hanging mock: its feet never touched the floor")
    missing = [c for c in _WALKING_COLUMNS if c not in cycles]
    if missing:
        raise RunError(f"{folder}: cycles lack {', '.join(missing)}: a walking fit needs every joint's target, "
                       "position, velocity and torque and the IMU's orientation and gyro")
    walking = cycles["state"] == meta["states"].index("walk")
    if walking.sum() < 2:
        raise RunError(f"{folder}: no walk cycles (the session ended at {meta.get('message')!r})")
    arrays = [cycles[c][walking].astype(float) for c in _WALKING_COLUMNS]
    return WalkingLog(folder.name, *arrays, str(meta.get("description_hash")))


def read_segment(folder: str | Path, robot: Robot) -> Segment:
    """The excitation of one run folder, from LEAD_S of standing before it to its end."""
    folder = Path(folder)
    meta, cycles = _read_for(folder, robot)
    if not meta.get("excitation"):
        raise RunError(f"{folder}: not an excitation run (hiwalk-deploy --excite with the robot hung): the hung "
                       "fit simulates the robot with its pelvis held (read_walking reads a walking run)")
    if meta.get("options", {}).get("mock") and meta.get("mock_initial") != "hanging":
        raise RunError(f"{folder}: the mock was not hanging (--initial hanging): its feet touched the floor")
    states = meta["states"]
    state = cycles["state"]
    walking = np.flatnonzero(state == states.index("walk"))
    if walking.size < 2:
        raise RunError(f"{folder}: the excitation never ran (no walk cycles; the session ended at "
                       f"{meta.get('message')!r})")
    times = cycles["time"].astype(float)
    first, last = walking[0], walking[-1]
    start = first
    while start > 0 and state[start - 1] == states.index("stand") and times[first] - times[start - 1] <= LEAD_S:
        start -= 1
    rows = slice(start, last + 1)
    targets = cycles["target"][rows].astype(float)
    positions, velocities = cycles["position"][rows].astype(float), cycles["velocity"][rows].astype(float)
    if not (np.isfinite(targets).all() and np.isfinite(positions).all() and np.isfinite(velocities).all()):
        raise RunError(f"{folder}: cycles {start}..{last}: a target or a reading is missing (not finite)")
    return Segment(folder.name, times[rows], targets, positions, velocities, str(meta.get("description_hash")))
