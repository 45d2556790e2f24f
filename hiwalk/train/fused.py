"""torch.compile where training asks for it: the env's tensor arithmetic is many small operations on (N, k)
tensors, whose per-call overhead is most of its cost; inductor fuses them into a few C++ loops."""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeVar

import torch

F = TypeVar("F", bound=Callable)


def fused(function: F, enabled: bool) -> F:
    """`function` compiled for fixed shapes (compiling happens at its first call), or itself when not enabled."""
    return torch.compile(function, dynamic=False) if enabled else function  # type: ignore[return-value]
