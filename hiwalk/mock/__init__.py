"""A MuJoCo Hi that speaks the motors' CAN protocol, for rehearsing the deploy stack without the robot.

`MockRobot` and its companions load MuJoCo, so they are imported on first use: hiwalk-mock's --help and the
robot's own install (which has no MuJoCo) import `hiwalk.mock.cli` without it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from hiwalk.mock.robot import MockFaults, MockRobot, MockStats

__all__ = ["MockFaults", "MockRobot", "MockStats"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from hiwalk.mock import robot

        return getattr(robot, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
