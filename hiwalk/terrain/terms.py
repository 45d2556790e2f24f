"""The terrain table: each tile type a small pure function over its parameters (mjlab's terrain terms).

A term maps the sample points of one square tile (x, y in m about the tile's centre), the tile's size (its one
physical parameter: a height in m or a slope in degrees) and its half width to the ground height there. Every
tile but the random ones meets its neighbours at height 0 along its edges, so tiles of any types sit side by
side; the random ones average half their size there. The pyramids (slopes, stairs) and the blocks keep a flat
platform at the centre, where a robot starts.

    heights = TERRAIN_TABLE["stairs_up"].function(x, y, 0.06, 2.0, rng)   # (R, C) m; a 4 m tile, edges at 0
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

PLATFORM_HALF_WIDTH = 0.5   # m: the flat square at a pyramid's or the blocks' centre, where robots start
STEP_WIDTH = 0.3            # m, stair tread: about 1.7 soles (0.175 m), Berkeley Humanoid's 0.3 m on a 0.85 m robot
BUMP_FEATURE = 0.1          # m between the random bumps' independent heights (the held-out checks' 0.1 m)
BLOCK_SIZE = 0.4            # m, side of a discrete block

HeightFunction = Callable[[np.ndarray, np.ndarray, float, float, np.random.Generator], np.ndarray]


def _from_edge(x: np.ndarray, y: np.ndarray, half: float) -> np.ndarray:
    """Distance inwards from the tile's square edge, stopping at the platform: 0 at the edge."""
    return np.clip(half - np.maximum(np.abs(x), np.abs(y)), 0.0, max(half - PLATFORM_HALF_WIDTH, 0.0))


def flat(x: np.ndarray, y: np.ndarray, size: float, half: float,
         rng: np.random.Generator) -> np.ndarray:
    """h = 0."""
    return np.zeros_like(x)


def random_rough(x: np.ndarray, y: np.ndarray, size: float, half: float,
                 rng: np.random.Generator) -> np.ndarray:
    """h ~ U(0, size) drawn independently every BUMP_FEATURE m, interpolated bilinearly in between."""
    count = int(np.ceil(2.0 * half / BUMP_FEATURE)) + 1
    knots = rng.uniform(0.0, size, (count, count))
    u = np.clip((x + half) / BUMP_FEATURE, 0.0, count - 1.0)
    v = np.clip((y + half) / BUMP_FEATURE, 0.0, count - 1.0)
    i, j = np.minimum(v.astype(int), count - 2), np.minimum(u.astype(int), count - 2)
    fv, fu = v - i, u - j
    return ((1 - fv) * ((1 - fu) * knots[i, j] + fu * knots[i, j + 1])
            + fv * ((1 - fu) * knots[i + 1, j] + fu * knots[i + 1, j + 1]))


def pyramid_slope_up(x: np.ndarray, y: np.ndarray, size: float, half: float,
                     rng: np.random.Generator) -> np.ndarray:
    """h = -tan(size deg) d, d the distance in from the edge (to the platform): a pit, walking out climbs."""
    return -np.tan(np.radians(size)) * _from_edge(x, y, half)


def pyramid_slope_down(x: np.ndarray, y: np.ndarray, size: float, half: float,
                       rng: np.random.Generator) -> np.ndarray:
    """h = tan(size deg) d: a peak, walking out descends."""
    return np.tan(np.radians(size)) * _from_edge(x, y, half)


def pyramid_stairs_up(x: np.ndarray, y: np.ndarray, size: float, half: float,
                      rng: np.random.Generator) -> np.ndarray:
    """h = -size floor(d / STEP_WIDTH): stairs down into a pit, so walking out climbs steps of `size` m."""
    return -size * np.floor(_from_edge(x, y, half) / STEP_WIDTH + 1e-9)


def pyramid_stairs_down(x: np.ndarray, y: np.ndarray, size: float, half: float,
                        rng: np.random.Generator) -> np.ndarray:
    """h = size floor(d / STEP_WIDTH): stairs up to a peak, walking out descends steps of `size` m."""
    return size * np.floor(_from_edge(x, y, half) / STEP_WIDTH + 1e-9)


def discrete_blocks(x: np.ndarray, y: np.ndarray, size: float, half: float,
                    rng: np.random.Generator) -> np.ndarray:
    """h ~ U(0, size) per BLOCK_SIZE square, 0 on the central platform."""
    count = int(np.ceil(2.0 * half / BLOCK_SIZE)) + 1
    blocks = rng.uniform(0.0, size, (count, count))
    i = np.clip(((y + half) / BLOCK_SIZE).astype(int), 0, count - 1)
    j = np.clip(((x + half) / BLOCK_SIZE).astype(int), 0, count - 1)
    on_platform = np.maximum(np.abs(x), np.abs(y)) < PLATFORM_HALF_WIDTH
    return np.where(on_platform, 0.0, blocks[i, j])


@dataclass(frozen=True)
class TerrainTerm:
    """One tile type: its height function, what its size means, its largest sensible size, and whether MuJoCo gets
    it as boxes: a term whose heights are constant over axis-aligned squares of whole samples (on any sample
    spacing that divides PLATFORM_HALF_WIDTH and STEP_WIDTH) can be built from box geoms, its risers vertical
    faces. The blocks could be too, but their thousand boxes cost more than the heightfield saves
    (docs/training.md, "Resolution and cost"), so they stay on it."""

    function: HeightFunction
    size_unit: str          # "m" or "deg"
    max_size: float
    boxes: bool = False


TERRAIN_TABLE: dict[str, TerrainTerm] = {   # the boxes' types first: the heightfield's columns side by side
    "flat": TerrainTerm(flat, "m", 0.0, boxes=True),
    "stairs_up": TerrainTerm(pyramid_stairs_up, "m", 0.3, boxes=True),
    "stairs_down": TerrainTerm(pyramid_stairs_down, "m", 0.3, boxes=True),
    "rough": TerrainTerm(random_rough, "m", 0.3),
    "slope_up": TerrainTerm(pyramid_slope_up, "deg", 40.0),
    "slope_down": TerrainTerm(pyramid_slope_down, "deg", 40.0),
    "blocks": TerrainTerm(discrete_blocks, "m", 0.3),
}
