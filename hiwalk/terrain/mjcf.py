"""The terrain in a MuJoCo model: hi.xml's floor plane turned into the terrain's heightfield and box geoms,
through MjSpec.

Every terrain geom takes the floor's contact classes, friction, solver parameters and material, so randomisation,
contacts and rendering treat it as they treated the plane; the heightfield keeps the floor's name. Box geoms are
MuJoCo's analytic box-box pair against the feet (a handful of steady contacts a foot); the heightfield is a convex
test per prism under the foot, with a contact set that changes as the foot rolls (docs/training.md, "What the
terrain costs"), so it carries only what boxes cannot (layout.py).
"""

from __future__ import annotations

import mujoco
import numpy as np

from hiwalk.terrain.layout import BURY, TerrainMap

FLOOR_GEOM = "floor"
HFIELD_NAME = "terrain"
BASE_DEPTH = 0.5    # m of solid below the heightfield's lowest point (MuJoCo's hfield size[3])
MIN_RELIEF = 1e-3   # m: a flat grid still needs an elevation range
# what a terrain geom copies from hi.xml's floor
FLOOR_ATTRIBUTES = ("contype", "conaffinity", "condim", "friction", "solref", "solimp", "priority",
                    "margin", "gap", "material", "rgba", "group")


def add_terrain(spec: mujoco.MjSpec, terrain: TerrainMap) -> None:
    """Replace the floor geom of `spec` by `terrain`'s heightfield and boxes (in place; compile afterwards). The
    heightfield spans only the samples it carries (cropped to them and one buried sample around); a terrain of
    boxes alone has none, and its first box takes the floor's name."""
    floor = spec.geom(FLOOR_GEOM)
    if floor is None:
        raise ValueError(f"the model has no geom named {FLOOR_GEOM!r} to replace with the terrain")
    bottom = float(terrain.heights.min()) - BURY
    boxes = [_add_box(spec, floor, box, bottom) for box in terrain.boxes()]
    crop = _carried(terrain)
    if crop is None:
        first = boxes.pop(0)
        floor.type, floor.size, floor.pos = first.type, first.size, first.pos
        spec.delete(first)
    else:
        _make_heightfield(spec, floor, terrain, crop)


def _add_box(spec: mujoco.MjSpec, floor: mujoco.MjsGeom, box: tuple[float, float, float, float, float],
             bottom: float) -> mujoco.MjsGeom:
    x0, x1, y0, y1, top = box
    geom = spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX,
                                   size=[0.5 * (x1 - x0), 0.5 * (y1 - y0), 0.5 * (top - bottom)],
                                   pos=[0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.5 * (top + bottom)])
    for attribute in FLOOR_ATTRIBUTES:
        setattr(geom, attribute, getattr(floor, attribute))
    return geom


def _carried(terrain: TerrainMap) -> tuple[slice, slice] | None:
    """The rows and columns of the samples the heightfield must hold: every sample not buried under the boxes,
    one more around; None when every sample is buried."""
    rows, cols = np.nonzero(terrain.field_heights > terrain.heights.min() - BURY)
    if rows.size == 0:
        return None
    n_rows, n_cols = terrain.heights.shape
    return (slice(max(rows.min() - 1, 0), min(rows.max() + 2, n_rows)),
            slice(max(cols.min() - 1, 0), min(cols.max() + 2, n_cols)))


def _make_heightfield(spec: mujoco.MjSpec, floor: mujoco.MjsGeom, terrain: TerrainMap,
                      crop: tuple[slice, slice]) -> None:
    heights = terrain.field_heights[crop]
    (x0, y0), scale = terrain.corner, terrain.scale
    x_min, x_max = x0 + crop[1].start * scale, x0 + (crop[1].stop - 1) * scale
    y_min, y_max = y0 + crop[0].start * scale, y0 + (crop[0].stop - 1) * scale
    low = float(heights.min())
    relief = max(float(heights.max()) - low, MIN_RELIEF)
    rows, cols = heights.shape
    # MuJoCo normalises the elevation data to [0, 1] and scales it by size[2] above the geom
    normalised = (heights - low) / relief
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
