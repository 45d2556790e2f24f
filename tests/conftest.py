"""Fixtures shared across the test folders."""

import logging
import os
from pathlib import Path

import pytest

# Warp compiles MuJoCo Warp's kernels for the CPU device once (about a minute and a half) and reuses them from
# this cache, inside the workspace (git ignores it), so that a CI run after the first skips the compile.
os.environ.setdefault("WARP_CACHE_PATH", str(Path(__file__).resolve().parents[1] / ".cache" / "warp"))

from hiwalk.logs import set_level
from hiwalk.train import cli as train_cli
from hiwalk.train.null_env import null_env_for


@pytest.fixture
def null_training_env(monkeypatch):
    """hiwalk-train's env factory replaced by the zero-cost env: the CLI trains in seconds."""
    monkeypatch.setattr(train_cli, "_make_env", lambda cfg, robot, seed, compiled: null_env_for(cfg, robot, seed))


@pytest.fixture(autouse=True)
def _log_level_reset():
    """A command's -v / -q sets hiwalk's log level for the process: each test starts at the default again."""
    yield
    set_level(logging.INFO)
