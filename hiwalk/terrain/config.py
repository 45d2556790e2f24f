"""The terrain settings (`terrain` section of the training config) and the tools' `--terrain` specs.

Training lays out `levels` x `columns` square tiles: a level is a row of tiles of one difficulty, a column one
type of the terrain table for every level, the columns shared among the types by `proportions` (so a flat
column, when flat has a share, is part of every level), and the environments shared among the types by the same
proportions whatever the columns (the default, one column a type, keeps the model's box count low). A tile of
level l of a type whose sizes are [lo, hi] is built at size lo + (hi - lo) l / (levels - 1).

The tools take one terrain at one size (`fixed_terrain`), written `rough:0.05` (bumps up to 5 cm), `slope:15`
(pyramids of 15 deg, up and down), `steps:0.06` (pyramid stairs of 6 cm, up and down), `blocks:0.06` (0.4 m
blocks up to 6 cm), `flat`, or a YAML file holding a terrain table (this section: on its own, or as the
`terrain` section of a run's config.yaml).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
from pathlib import Path
from typing import Annotated, Any

import yaml
from pydantic import AfterValidator, Field

from hiwalk.terrain import SPEC_HELP
from hiwalk.terrain.terms import TERRAIN_TABLE
from hiwalk.train.sections import ConfigError, Flag, Integer, Number, section

NonNegative = Annotated[Number, Field(ge=0)]


def _known_types(table: dict[str, Any]) -> dict[str, Any]:
    unknown = sorted(set(table) - set(TERRAIN_TABLE))
    if unknown:
        raise ValueError(f"unknown terrain type {unknown[0]!r} (expected one of {', '.join(TERRAIN_TABLE)})")
    return table


def _ordered_sizes(table: dict[str, tuple[float, float]]) -> dict[str, tuple[float, float]]:
    for name, (low, high) in _known_types(table).items():
        if low > high:
            raise ValueError(f"{name}: expected low <= high, got [{low}, {high}]")
        if high > TERRAIN_TABLE[name].max_size:
            raise ValueError(f"{name}: expected sizes up to {TERRAIN_TABLE[name].max_size:g} "
                             f"{TERRAIN_TABLE[name].size_unit}, got {high}")
    return table


def _some_share(table: dict[str, float]) -> dict[str, float]:
    if not any(share > 0 for share in _known_types(table).values()):
        raise ValueError("expected a share > 0 for at least one terrain type")
    return table


Proportions = Annotated[dict[str, NonNegative], AfterValidator(_some_share)]
Sizes = Annotated[dict[str, tuple[NonNegative, NonNegative]], AfterValidator(_ordered_sizes)]

# the floors' sizes (bumps 5 cm, blocks and stairs 6 cm, slopes 15 deg) lie in the upper half of each range,
# as legged_gym's and Berkeley Humanoid's curricula go past what they are scored on
DEFAULT_PROPORTIONS = {"flat": 0.1, "rough": 0.2, "slope_up": 0.1, "slope_down": 0.1, "stairs_up": 0.15,
                       "stairs_down": 0.15, "blocks": 0.2}
DEFAULT_SIZES = {"rough": (0.01, 0.08), "slope_up": (0.0, 22.0), "slope_down": (0.0, 22.0),
                 "stairs_up": (0.01, 0.1), "stairs_down": (0.01, 0.1), "blocks": (0.01, 0.1)}


@section("terrain")
class TerrainConfig:
    """A grid of tiles (levels x columns) in one MuJoCo heightfield, and the per-environment curriculum over it."""

    enabled: Flag = Field(False, description="false: hi.xml's flat plane, no curriculum")
    tile_size: Number = Field(4.0, gt=0, description="m, side of a square tile")
    horizontal_scale: Number = Field(0.1, gt=0, description="m between heightfield samples (legged_gym's 0.1)")
    levels: Integer = Field(10, ge=1, description="difficulty levels (rows of tiles)")
    columns: Integer = Field(7, ge=1, description="tiles per level, shared among the types by proportion")
    border: Number = Field(4.0, ge=0, description="m of flat ground around the grid")
    proportions: Proportions = Field(default_factory=lambda: dict(DEFAULT_PROPORTIONS),
                                     description="share of the environments (and columns) of each terrain type")
    sizes: Sizes = Field(default_factory=lambda: dict(DEFAULT_SIZES), description=(
        "[easiest, hardest] size of each type: m (rough, stairs, blocks) or deg (slopes)"))
    start_levels: Integer = Field(4, ge=1, description="environments start on a level below this")
    promote_distance: Number = Field(2.0, gt=0, description=(
        "m from its start an episode must end to move its environment a level up (half a tile)"))
    demote_share: Number = Field(0.5, ge=0, le=1, description=(
        "an episode ending nearer its start than this share of its commanded distance moves a level down"))
    spawn_radius: tuple[NonNegative, NonNegative] = Field((0.0, 0.3), description=(
        "m, [min, max] distance of a start from its tile's centre, in a random direction"))
    seed: Integer = Field(0, ge=0, description="seed of the random tiles (bumps, blocks)")

    def __post_init__(self) -> None:
        samples = self.tile_size / self.horizontal_scale
        if abs(samples - round(samples)) > 1e-6:
            raise ValueError(f"horizontal_scale: {self.horizontal_scale} m does not divide "
                             f"tile_size {self.tile_size} m (expected a whole number of samples)")
        if self.spawn_radius[0] > self.spawn_radius[1]:
            raise ValueError(f"spawn_radius: expected min <= max, got {list(self.spawn_radius)}")
        for name, share in self.proportions.items():
            if share > 0 and name != "flat" and name not in self.sizes:
                raise ValueError(f"sizes.{name}: missing (the type has a share)")

    def table(self) -> dict[str, Any]:
        """The settings as plain values (lists, not tuples), as the training config's `terrain` section holds them."""
        return json.loads(json.dumps(dataclasses.asdict(self)))

    def size_of(self, name: str, level: int) -> float:
        """The size of a tile of type `name` on `level`: linear in the level between the type's sizes."""
        if name == "flat":
            return 0.0
        low, high = self.sizes[name]
        return low + (high - low) * (level / (self.levels - 1) if self.levels > 1 else 1.0)

    def column_types(self) -> list[str]:
        """The type of each column: the columns shared among the types by proportion (largest remainder)."""
        shares = {name: share for name, share in self.proportions.items() if share > 0}
        total = sum(shares.values())
        exact = {name: self.columns * share / total for name, share in shares.items()}
        counts = {name: math.floor(value) for name, value in exact.items()}
        by_remainder = sorted(exact, key=lambda name: exact[name] - counts[name], reverse=True)
        for name in by_remainder[:self.columns - sum(counts.values())]:
            counts[name] += 1
        return [name for name in TERRAIN_TABLE for _ in range(counts.get(name, 0))]


    def column_shares(self) -> list[float]:
        """The share of the environments on each column: its type's proportion, split evenly among the type's
        columns."""
        types = self.column_types()
        total = sum(self.proportions[name] for name in set(types))
        return [self.proportions[name] / total / types.count(name) for name in types]


class TerrainSpecError(ValueError):
    """A `--terrain` value that cannot be used; the message says what was expected."""


# spec name -> (terrain types, unit, largest size)
SPEC_KINDS: dict[str, tuple[tuple[str, ...], str, float]] = {
    "rough": (("rough",), "m", 0.3), "slope": (("slope_up", "slope_down"), "deg", 40.0),
    "steps": (("stairs_up", "stairs_down"), "m", 0.3), "blocks": (("blocks",), "m", 0.3),
}
FIXED_TILE_SIZE = 8.0   # m: 4 m from the centre to the edge, 10 s at 0.4 m/s

def fixed_terrain(kind: str, size: float, **settings: Any) -> TerrainConfig:
    """One terrain of the spec kinds at one size: one level of tiles FIXED_TILE_SIZE m wide, robots starting
    at the tiles' centres."""
    types, _, _ = SPEC_KINDS[kind]
    # 0.05 m samples: a stair's riser is a ramp one sample wide, steeper than training's 0.1 m
    table: dict[str, Any] = dict(enabled=True, tile_size=FIXED_TILE_SIZE, horizontal_scale=0.05, levels=1,
                                 columns=len(types), border=4.0, proportions=dict.fromkeys(types, 1.0),
                                 sizes={t: (size, size) for t in types}, start_levels=1, spawn_radius=(0.0, 0.0))
    return TerrainConfig(**{**table, **settings})


def parse_terrain(text: str) -> TerrainConfig:
    """A `--terrain` value as a TerrainConfig; raises TerrainSpecError (one line) for anything else."""
    text = text.strip()
    if text == "flat":
        return TerrainConfig(enabled=False)
    kind, sep, value = text.partition(":")
    if sep and kind in SPEC_KINDS:
        _, unit, largest = SPEC_KINDS[kind]
        try:
            size = float(value)
        except ValueError:
            size = math.nan
        if not math.isfinite(size) or not 0 < size <= largest:
            raise TerrainSpecError(f"expected {kind}:SIZE with SIZE in (0, {largest:g}] {unit}, got {text!r}")
        return fixed_terrain(kind, size)
    path = Path(text)
    if not path.is_file():
        raise TerrainSpecError(f"expected {SPEC_HELP}, got {text!r}")
    return load_terrain_file(path)


def terrain_argument(text: str) -> TerrainConfig:
    """The argparse type of the tools' `--terrain`: a refused value is `argument --terrain: expected ...`."""
    try:
        return parse_terrain(text)
    except TerrainSpecError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def load_terrain_file(path: Path) -> TerrainConfig:
    """A terrain table from YAML: the terrain section's keys, at the top or under `terrain`."""
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise TerrainSpecError(f"{path}: not a readable YAML file ({str(exc).splitlines()[0]})") from None
    if isinstance(data, dict) and isinstance(data.get("terrain"), dict):
        data = data["terrain"]
    if not isinstance(data, dict):
        raise TerrainSpecError(f"{path}: expected a mapping of terrain settings")
    try:
        return TerrainConfig(**{"enabled": True, **data})
    except (ConfigError, TypeError) as exc:
        raise TerrainSpecError(f"{path}: {exc}") from None
