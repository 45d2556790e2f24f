"""Fixtures shared across the test folders."""

import pytest

from hiwalk.train import cli as train_cli
from hiwalk.train.null_env import null_env_for


@pytest.fixture
def null_training_env(monkeypatch):
    """hiwalk-train's env factory replaced by the zero-cost env: the CLI trains in seconds."""
    monkeypatch.setattr(train_cli, "_make_env", lambda cfg, robot, seed, compiled: null_env_for(cfg, robot, seed))
