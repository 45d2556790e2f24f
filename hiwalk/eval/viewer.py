"""hiwalk-play --viewer: MuJoCo's interactive viewer on the simulated robot while the policy walks it, in real time.

The policy steps the evaluation environment as in any play; before each step the viewer is shown the robot's
state and the step waits for the wall clock. Closing the window lets the rest of the run finish unwatched.
"""

from __future__ import annotations

import os
import sys
import time
from typing import TYPE_CHECKING

import numpy as np

from hiwalk.eval.video import follow_camera

if TYPE_CHECKING:
    import mujoco


class ViewerError(RuntimeError):
    """The viewer cannot open here; the message is one line."""


def display_missing() -> str | None:
    """Why no window can open here (None when one may)."""
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return "no display here (neither DISPLAY nor WAYLAND_DISPLAY is set): use --video to render offscreen"
    return None


class LiveViewer:
    """A passive MuJoCo viewer showing one robot's qpos at the policy's rate."""

    def __init__(self, policy_dt: float) -> None:
        self.policy_dt = policy_dt
        self._handle = None
        self._data: mujoco.MjData | None = None
        self._started = 0.0
        self._shown = 0

    def open(self, model: mujoco.MjModel, follow_body: str) -> None:
        import mujoco
        import mujoco.viewer

        self._data = mujoco.MjData(model)
        try:
            self._handle = mujoco.viewer.launch_passive(model, self._data, show_left_ui=False)
        except Exception as exc:  # GLFW's and the platform's own failures (no display, macOS without mjpython)
            reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise ViewerError(f"--viewer: MuJoCo's viewer does not open here ({reason})") from None
        camera = follow_camera(model, follow_body)
        self._handle.cam.type, self._handle.cam.trackbodyid = camera.type, camera.trackbodyid
        self._handle.cam.distance, self._handle.cam.elevation = camera.distance, camera.elevation
        self._handle.cam.azimuth = camera.azimuth
        self._started = time.perf_counter()

    @property
    def watching(self) -> bool:
        return self._handle is not None and self._handle.is_running()

    def show(self, qpos: np.ndarray) -> None:
        """Draw this state, then wait until the wall clock reaches it; nothing once the window is closed."""
        import mujoco

        if not self.watching:
            return
        with self._handle.lock():
            self._data.qpos[:] = qpos
            mujoco.mj_forward(self._handle.m, self._data)
        self._handle.sync()
        self._shown += 1
        lag = self._started + self._shown * self.policy_dt - time.perf_counter()
        if lag > 0:
            time.sleep(lag)

    def close(self) -> None:
        if self._handle is not None:
            self._handle.close()
