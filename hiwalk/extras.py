"""hiwalk's optional parts (pyproject.toml's extras), and the one line that says how to install a missing one.

The robot's install (`pip install hiwalk`) has neither MuJoCo nor torch; a command that needs them says so
instead of failing on an import.
"""

from __future__ import annotations

from importlib.util import find_spec

EXTRA_MODULES = {
    "mock": ("mujoco",),
    "train": ("mujoco", "torch", "rsl_rl", "tensordict", "onnx"),
    "gpu": ("mujoco", "torch", "rsl_rl", "tensordict", "onnx", "warp", "mujoco_warp"),
    "wandb": ("mujoco", "torch", "rsl_rl", "tensordict", "onnx", "wandb"),
    "gamepad": ("evdev",),
    "sysid": ("mujoco", "scipy", "absl", "matplotlib"),
}


def missing_extra(extra: str) -> str | None:
    """None when every library of `extra` is installed, else what is missing and how to install it."""
    missing = [module for module in EXTRA_MODULES[extra] if find_spec(module) is None]
    if not missing:
        return None
    return f"needs {', '.join(missing)}, not installed here: pip install 'hiwalk[{extra}]'"
