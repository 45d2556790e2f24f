"""Run folders as a fit needs them: the cycles of a hung robot's excitation (hiwalk-deploy --excite), each
cycle's sent targets and measured positions and velocities, from a little before the excitation to its end.

Read with hiwalk.deploy.telemetry's reader; a folder that is not such a run is refused in one line naming it
(RunError). No MuJoCo here: a run is checked before anything heavy loads.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hiwalk.deploy.telemetry import RunFolderError, read_run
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


def read_segment(folder: str | Path, robot: Robot) -> Segment:
    """The excitation of one run folder, from LEAD_S of standing before it to its end."""
    folder = Path(folder)
    try:
        meta, cycles, _ = read_run(folder)
    except RunFolderError as exc:
        raise RunError(str(exc)) from None
    if meta.get("joint_names") != list(robot.joint_names):
        raise RunError(f"{folder}: joint_names differ from robot.yaml's (another robot description)")
    if not meta.get("excitation"):
        raise RunError(f"{folder}: not an excitation run (hiwalk-deploy --excite with the robot hung); a walking "
                       "run has no base state to simulate from (docs/sysid.md)")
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
