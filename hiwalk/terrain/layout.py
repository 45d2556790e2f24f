"""The terrain as one height grid: the tiles of a TerrainConfig laid out side by side, and the ground height
under any point.

Tile (level l, column c) is centred at (l, c) x tile_size in the world, so tile (0, 0), where the tools put
their one robot, is centred at the origin; the whole grid is shifted vertically so that the ground at the
origin is at z = 0 (a robot standing there stands as it does on hi.xml's plane). Heights are sampled every
`horizontal_scale` m, rows along y and columns along x, as MuJoCo's heightfields are.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import ModuleType
from typing import Any

import numpy as np

from hiwalk.terrain.config import TerrainConfig
from hiwalk.terrain.terms import TERRAIN_TABLE


@dataclass(frozen=True)
class TerrainMap:
    heights: np.ndarray        # (rows, cols) m: sample (i, j) at (x0 + j scale, y0 + i scale)
    corner: tuple[float, float]  # (x0, y0), m, the world position of sample (0, 0)
    scale: float               # m between samples
    tile_size: float
    column_types: tuple[str, ...]
    tile_sizes: np.ndarray     # (levels, columns): the size each tile was built at
    centres: np.ndarray        # (levels, columns, 3) m: each tile's centre on its ground

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) m of the heightfield."""
        rows, cols = self.heights.shape
        x0, y0 = self.corner
        return x0, x0 + (cols - 1) * self.scale, y0, y0 + (rows - 1) * self.scale

    def ground_height(self, xy: np.ndarray) -> np.ndarray:
        """The ground height (..., ) under the world points xy (..., 2); beyond the grid, its edge's."""
        return ground_height(np, self.heights, self.corner, self.scale, xy)


def build_terrain(cfg: TerrainConfig) -> TerrainMap:
    """The height grid of `cfg`'s tiles (each built by its type's term at its level's size) within a flat border.
    Pure: the same config gives the same grid (the random tiles draw from `cfg.seed`)."""
    types = cfg.column_types()
    cells = round(cfg.tile_size / cfg.horizontal_scale)
    border = int(np.ceil(cfg.border / cfg.horizontal_scale))
    scale, half = cfg.horizontal_scale, 0.5 * cfg.tile_size
    # cell-centred tile samples: sample k of a tile sits at -half + (k + 0.5) scale, no sample on a tile edge
    local = -half + (np.arange(cells) + 0.5) * scale
    x, y = np.meshgrid(local, local)
    heights = np.zeros((2 * border + cfg.columns * cells, 2 * border + cfg.levels * cells))
    sizes = np.zeros((cfg.levels, cfg.columns))
    rng = np.random.default_rng(cfg.seed)
    for level in range(cfg.levels):
        for column, name in enumerate(types):
            sizes[level, column] = cfg.size_of(name, level)
            tile = TERRAIN_TABLE[name].function(x, y, sizes[level, column], half, rng)
            rows = slice(border + column * cells, border + (column + 1) * cells)
            cols = slice(border + level * cells, border + (level + 1) * cells)
            heights[rows, cols] = tile
    corner = (-half - (border - 0.5) * scale, -half - (border - 0.5) * scale)
    centres_xy = np.stack(np.meshgrid(np.arange(cfg.levels), np.arange(cfg.columns), indexing="ij"),
                          axis=-1) * cfg.tile_size
    at_origin = float(ground_height(np, heights, corner, scale, np.zeros(2)))
    heights = heights - at_origin
    ground = ground_height(np, heights, corner, scale, centres_xy.astype(float))
    centres = np.concatenate([centres_xy, ground[..., None]], axis=-1)
    return TerrainMap(heights, corner, scale, cfg.tile_size, tuple(types), sizes, centres)


def ground_height(xp: ModuleType, heights: Any, corner: tuple[float, float], scale: float, xy: Any) -> Any:
    """h(x, y) interpolated on the grid's triangles as MuJoCo's heightfield surface is (each cell split along
    its diagonal from sample (i, j) to (i + 1, j + 1)); points beyond the grid take its edge. `xp` is numpy
    or torch, `heights` and `xy` its arrays."""
    rows, cols = heights.shape
    u = xp.clip((xy[..., 0] - corner[0]) / scale, 0.0, cols - 1.0)
    v = xp.clip((xy[..., 1] - corner[1]) / scale, 0.0, rows - 1.0)
    j = xp.clip(xp.floor(u), 0, cols - 2)
    i = xp.clip(xp.floor(v), 0, rows - 2)
    fu, fv = u - j, v - i
    j, i = _as_index(xp, j), _as_index(xp, i)
    h00, h11 = heights[i, j], heights[i + 1, j + 1]
    upper = fv > fu  # the triangle (i, j), (i + 1, j), (i + 1, j + 1)
    h_other = xp.where(upper, heights[i + 1, j], heights[i, j + 1])
    low_weight, high_weight = xp.where(upper, fu, fv), xp.where(upper, fv, fu)
    return h00 + high_weight * (h_other - h00) + low_weight * (h11 - h_other)


def _as_index(xp: ModuleType, values: Any) -> Any:
    return values.long() if xp.__name__ == "torch" else values.astype(np.int64)
