"""Errors of training's files that a user can cause, importable without torch (the CLIs catch them)."""

from __future__ import annotations


class CheckpointError(ValueError):
    """A checkpoint that is refused or cannot be read; the message names the file and is one line."""
