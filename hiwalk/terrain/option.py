"""The tools' `--terrain` option: its help and its argparse type, which loads the terrain schema only when the
option is given, so that a command's --help stays light."""

from __future__ import annotations

from typing import TYPE_CHECKING

from hiwalk.terrain import SPEC_HELP

if TYPE_CHECKING:
    from hiwalk.terrain.config import TerrainConfig

__all__ = ["SPEC_HELP", "terrain_option"]


def terrain_option(text: str) -> TerrainConfig:
    """`--terrain SPEC`: hiwalk.terrain.config.terrain_argument, loaded on first use."""
    from hiwalk.terrain.config import terrain_argument

    return terrain_argument(text)
