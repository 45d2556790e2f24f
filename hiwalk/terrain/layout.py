"""The terrain as one height grid: the tiles of a TerrainConfig laid out side by side, what of it MuJoCo gets as
box geoms and what as a heightfield, and the ground height under any point.

Tile (level l, column c) is centred at (l, c) x tile_size in the world, so tile (0, 0), where the tools put
their one robot, is centred at the origin; the whole grid is shifted vertically so that the ground at the
origin is at z = 0 (a robot standing there stands as it does on hi.xml's plane). Heights are sampled every
`horizontal_scale` m, rows along y and columns along x, as MuJoCo's heightfields are.

The samples of the tiles whose term is built from boxes (terms.py: flat and the stairs) and of the border are
"boxed": each such sample's cell (the square of one sample spacing about it) is the top of a box geom at the
sample's height, equal cells merged into rectangles. The heightfield carries the other tiles; under the boxes its
samples are buried (`BURY` m below the lowest ground) except the boxed samples next to a heightfield sample, which
keep their height so that the heightfield's triangles meet its neighbours as before. The ground is the higher of
the two surfaces, which is what MuJoCo collides with.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from types import ModuleType
from typing import Any

import numpy as np

from hiwalk.terrain.config import TerrainConfig
from hiwalk.terrain.terms import TERRAIN_TABLE

BURY = 0.5  # m below the lowest ground: the heightfield under the boxes, out of the feet's reach


@dataclass(frozen=True)
class TerrainMap:
    heights: np.ndarray        # (rows, cols) m: sample (i, j) at (x0 + j scale, y0 + i scale)
    corner: tuple[float, float]  # (x0, y0), m, the world position of sample (0, 0)
    scale: float               # m between samples
    tile_size: float
    column_types: tuple[str, ...]
    tile_sizes: np.ndarray     # (levels, columns): the size each tile was built at
    centres: np.ndarray        # (levels, columns, 3) m: each tile's centre on its ground
    boxed: np.ndarray          # (rows, cols) bool: the sample's cell is a box top

    @cached_property
    def field_heights(self) -> np.ndarray:
        """(rows, cols) m: the heightfield's samples, those under the boxes buried (but the boxed samples next to
        a heightfield sample)."""
        interior = self.boxed.copy()
        padded = np.pad(self.boxed, 1, mode="edge")
        rows, cols = self.boxed.shape
        for di in range(3):
            for dj in range(3):
                interior &= padded[di:di + rows, dj:dj + cols]
        return np.where(interior, self.heights.min() - BURY, self.heights)

    @cached_property
    def box_tops(self) -> np.ndarray:
        """(rows, cols) m: the height of each boxed cell's top, -inf where the heightfield is the ground."""
        return np.where(self.boxed, self.heights, -np.inf)

    def boxes(self) -> list[tuple[float, float, float, float, float]]:
        """The box tops as (x_min, x_max, y_min, y_max, z) m: maximal runs of equal boxed cells along x, runs of
        equal extent and height in consecutive rows merged."""
        (x0, y0), scale = self.corner, self.scale
        found, open_runs = [], {}
        rows = self.boxed.shape[0]
        for i in range(rows + 1):
            runs = set(_runs(self.heights[i], self.boxed[i])) if i < rows else set()
            for run in set(open_runs) - runs:
                j0, j1, z = run
                found.append((x0 + (j0 - 0.5) * scale, x0 + (j1 + 0.5) * scale,
                              y0 + (open_runs.pop(run) - 0.5) * scale, y0 + (i - 0.5) * scale, z))
            for run in runs - set(open_runs):
                open_runs[run] = i
        return sorted(found)

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) m of the heightfield."""
        rows, cols = self.heights.shape
        x0, y0 = self.corner
        return x0, x0 + (cols - 1) * self.scale, y0, y0 + (rows - 1) * self.scale

    def ground_height(self, xy: np.ndarray) -> np.ndarray:
        """The ground height (..., ) under the world points xy (..., 2); beyond the grid, its edge's."""
        return ground_height(np, self.field_heights, self.box_tops, self.corner, self.scale, xy)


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
    boxed = np.ones(heights.shape, dtype=bool)
    sizes = np.zeros((cfg.levels, cfg.columns))
    rng = np.random.default_rng(cfg.seed)
    for level in range(cfg.levels):
        for column, name in enumerate(types):
            sizes[level, column] = cfg.size_of(name, level)
            tile = TERRAIN_TABLE[name].function(x, y, sizes[level, column], half, rng)
            rows = slice(border + column * cells, border + (column + 1) * cells)
            cols = slice(border + level * cells, border + (level + 1) * cells)
            heights[rows, cols] = tile
            boxed[rows, cols] = TERRAIN_TABLE[name].boxes
    corner = (-half - (border - 0.5) * scale, -half - (border - 0.5) * scale)
    centres_xy = np.stack(np.meshgrid(np.arange(cfg.levels), np.arange(cfg.columns), indexing="ij"),
                          axis=-1) * cfg.tile_size
    unplaced = TerrainMap(heights, corner, scale, cfg.tile_size, tuple(types), sizes, np.zeros(0), boxed)
    heights = heights - float(unplaced.ground_height(np.zeros(2)))
    placed = TerrainMap(heights, corner, scale, cfg.tile_size, tuple(types), sizes, np.zeros(0), boxed)
    ground = placed.ground_height(centres_xy.astype(float))
    centres = np.concatenate([centres_xy, ground[..., None]], axis=-1)
    return TerrainMap(heights, corner, scale, cfg.tile_size, tuple(types), sizes, centres, boxed)


def _runs(heights: np.ndarray, boxed: np.ndarray) -> list[tuple[int, int, float]]:
    """The maximal runs (first, last sample, height) of boxed samples of equal height in one row."""
    change = np.flatnonzero((np.diff(heights) != 0) | (np.diff(boxed) != 0)) + 1
    starts, ends = np.concatenate([[0], change]), np.concatenate([change, [len(heights)]]) - 1
    return [(int(a), int(b), float(heights[a])) for a, b in zip(starts, ends, strict=True) if boxed[a]]


def ground_height(xp: ModuleType, field: Any, tops: Any, corner: tuple[float, float], scale: float,
                  xy: Any) -> Any:
    """h(x, y): the higher of the heightfield `field` interpolated on its triangles as MuJoCo's surface is (each
    cell split along its diagonal from sample (i, j) to (i + 1, j + 1)) and the box top `tops` of the cell the
    point lies in (-inf: no box); points beyond the grid take its edge. `xp` is numpy or torch, the arrays its."""
    rows, cols = field.shape
    u = xp.clip((xy[..., 0] - corner[0]) / scale, 0.0, cols - 1.0)
    v = xp.clip((xy[..., 1] - corner[1]) / scale, 0.0, rows - 1.0)
    j = xp.clip(xp.floor(u), 0, cols - 2)
    i = xp.clip(xp.floor(v), 0, rows - 2)
    fu, fv = u - j, v - i
    j, i = _as_index(xp, j), _as_index(xp, i)
    h00, h11 = field[i, j], field[i + 1, j + 1]
    upper = fv > fu  # the triangle (i, j), (i + 1, j), (i + 1, j + 1)
    h_other = xp.where(upper, field[i + 1, j], field[i, j + 1])
    low_weight, high_weight = xp.where(upper, fu, fv), xp.where(upper, fv, fu)
    surface = h00 + high_weight * (h_other - h00) + low_weight * (h11 - h_other)
    cell_i, cell_j = _as_index(xp, xp.floor(v + 0.5)), _as_index(xp, xp.floor(u + 0.5))
    return xp.maximum(surface, tops[cell_i, cell_j])


def _as_index(xp: ModuleType, values: Any) -> Any:
    return values.long() if xp.__name__ == "torch" else values.astype(np.int64)
