"""The terrain in a MuJoCo model: hi.xml's floor plane turned into a heightfield geom, through MjSpec.

The geom keeps the floor's name, contact classes, friction and material, so randomisation, contacts and
rendering treat it as they treated the plane.
"""

from __future__ import annotations

import mujoco
import numpy as np

from hiwalk.terrain.layout import TerrainMap

FLOOR_GEOM = "floor"
HFIELD_NAME = "terrain"
BASE_DEPTH = 0.5    # m of solid below the lowest point (MuJoCo's hfield size[3])
MIN_RELIEF = 1e-3   # m: a flat grid still needs an elevation range


def add_terrain(spec: mujoco.MjSpec, terrain: TerrainMap) -> None:
    """Replace the floor geom of `spec` by a heightfield of `terrain` (in place; compile afterwards)."""
    floor = spec.geom(FLOOR_GEOM)
    if floor is None:
        raise ValueError(f"the model has no geom named {FLOOR_GEOM!r} to replace with the terrain")
    x_min, x_max, y_min, y_max = terrain.extent
    low = float(terrain.heights.min())
    relief = max(float(terrain.heights.max()) - low, MIN_RELIEF)
    rows, cols = terrain.heights.shape
    # MuJoCo normalises the elevation data to [0, 1] and scales it by size[2] above the geom
    normalised = (terrain.heights - low) / relief
    spec.add_hfield(name=HFIELD_NAME, nrow=rows, ncol=cols,
                    size=[0.5 * (x_max - x_min), 0.5 * (y_max - y_min), relief, BASE_DEPTH],
                    userdata=normalised.astype(np.float32).ravel().tolist())
    floor.type = mujoco.mjtGeom.mjGEOM_HFIELD
    floor.hfieldname = HFIELD_NAME
    floor.pos = [0.5 * (x_min + x_max), 0.5 * (y_min + y_max), low]


def terrain_model_spec(mjcf_path: str, terrain: TerrainMap | None) -> mujoco.MjSpec:
    """hi.xml as an MjSpec, with the terrain when there is one."""
    spec = mujoco.MjSpec.from_file(mjcf_path)
    if terrain is not None:
        add_terrain(spec, terrain)
    return spec
