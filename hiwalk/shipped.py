"""The folders shipped with hiwalk: the robot descriptions and the trained policies.

An installed hiwalk carries them inside the package (pyproject.toml maps the repository's `robot_configs/` and
`policies/` into it when the wheel is built); a checkout, editable install included, keeps them at the top of the
repository, where they are edited.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path


def shipped(folder: str) -> Path:
    """`folder` inside the installed package, else at the top of the checkout this module lives in."""
    installed = files("hiwalk") / folder
    if installed.is_dir():
        return Path(str(installed))
    return Path(__file__).resolve().parent.parent / folder


ROBOT_CONFIGS = shipped("robot_configs")
POLICIES = shipped("policies")
DEFAULT_ROBOT_DIR = ROBOT_CONFIGS / "hi"
DEFAULT_POLICY = POLICIES / "hi_lstm.onnx"
