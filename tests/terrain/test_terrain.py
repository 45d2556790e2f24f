"""The terrain generator: each term's heights as specified, the tiles laid out by level and type, the grid as
MuJoCo's heightfield (checked with MuJoCo's own ray casts), and the `--terrain` specs."""

import math

import mujoco
import numpy as np
import pytest

from hiwalk.robot import load_robot
from hiwalk.terrain import terms
from hiwalk.terrain.config import TerrainConfig, TerrainSpecError, fixed_terrain, parse_terrain
from hiwalk.terrain.layout import build_terrain
from hiwalk.terrain.mjcf import terrain_model_spec
from hiwalk.train.sections import ConfigError

HALF = 2.0
_local = -HALF + (np.arange(80) + 0.5) * 0.05
X, Y = np.meshgrid(_local, _local)


def run(name: str, size: float, seed: int = 0) -> np.ndarray:
    return terms.TERRAIN_TABLE[name].function(X, Y, size, HALF, np.random.default_rng(seed))


def test_every_term_is_pure_and_keeps_its_flat_start_where_it_has_one():
    for name in terms.TERRAIN_TABLE:
        np.testing.assert_array_equal(run(name, 0.05, seed=3), run(name, 0.05, seed=3))
        assert run(name, 0.05).shape == X.shape
    centre = np.maximum(np.abs(X), np.abs(Y)) < terms.PLATFORM_HALF_WIDTH
    for name in ("slope_up", "slope_down", "stairs_up", "stairs_down", "blocks"):
        heights = run(name, 10.0 if "slope" in name else 0.06)
        assert np.ptp(heights[centre]) == 0.0, name


def test_slopes_have_their_angle_and_meet_the_neighbours_at_zero():
    for name, sign in (("slope_up", 1.0), ("slope_down", -1.0)):
        heights = run(name, 15.0)
        along_x = heights[40, 60:] # y near 0, x from 0.025 m out to the edge: on the +x face
        rise = np.diff(along_x) / 0.05
        np.testing.assert_allclose(rise[rise != 0], sign * math.tan(math.radians(15.0)), rtol=1e-9)
        assert abs(heights[40, -1]) < 0.05 * math.tan(math.radians(15.0)) + 1e-12  # half a sample from the edge
    peak = run("slope_down", 15.0).max()
    assert peak == pytest.approx(math.tan(math.radians(15.0)) * (HALF - terms.PLATFORM_HALF_WIDTH), abs=0.02)


def test_stairs_rise_by_their_step_height_every_tread():
    up, down = run("stairs_up", 0.06), run("stairs_down", 0.06)
    np.testing.assert_allclose(up, -down)
    levels = np.unique(np.round(down, 9))
    np.testing.assert_allclose(np.diff(levels), 0.06)
    assert levels[0] == 0.0 and len(levels) == int((HALF - terms.PLATFORM_HALF_WIDTH) / terms.STEP_WIDTH) + 1
    walked_out = down[40, 40:]
    changes = np.flatnonzero(np.diff(walked_out))
    np.testing.assert_allclose(np.diff(changes) * 0.05, terms.STEP_WIDTH)


def test_random_tiles_stay_within_their_size():
    rough, blocks = run("rough", 0.05), run("blocks", 0.06)
    assert rough.min() >= 0.0 and rough.max() <= 0.05 and np.ptp(rough) > 0.04
    assert blocks.min() >= 0.0 and blocks.max() <= 0.06
    # a block is one height over its 0.4 m square
    block = blocks[0:8, 0:8]
    assert np.ptp(block) == 0.0 and np.ptp(blocks) > 0.03


def test_the_layout_puts_each_type_in_its_column_and_grows_the_size_with_the_level():
    cfg = TerrainConfig(enabled=True, tile_size=2.0, horizontal_scale=0.1, levels=3, columns=2, border=1.0,
                        proportions={"stairs_down": 1.0, "flat": 1.0}, sizes={"stairs_down": (0.02, 0.1)})
    terrain = build_terrain(cfg)
    assert terrain.column_types == ("flat", "stairs_down")
    np.testing.assert_allclose(terrain.tile_sizes, [[0.0, 0.02], [0.0, 0.06], [0.0, 0.1]])
    assert terrain.ground_height(np.zeros(2)) == pytest.approx(0.0)   # the tools' robot stands at the origin
    np.testing.assert_allclose(terrain.centres[:, 0, :2], [[0, 0], [2, 0], [4, 0]])
    np.testing.assert_allclose(terrain.centres[:, 1, 2], [0.02, 0.06, 0.1], atol=1e-9)  # 0.5 m up: one step
    x_min, x_max, y_min, y_max = terrain.extent
    assert (x_min, x_max) == pytest.approx((-2.0 + 0.05, 6.0 - 0.05))
    assert (y_min, y_max) == pytest.approx((-2.0 + 0.05, 4.0 - 0.05))
    np.testing.assert_array_equal(build_terrain(cfg).heights, terrain.heights)


def test_the_heightfield_in_the_model_is_the_grid_mujoco_collides_with():
    terrain = build_terrain(TerrainConfig(enabled=True, levels=2, columns=7, tile_size=2.0, border=0.5,
                                          proportions=dict.fromkeys(terms.TERRAIN_TABLE, 1.0)))
    model = terrain_model_spec(str(load_robot().mjcf_path), terrain).compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    rng = np.random.default_rng(0)
    x_min, x_max, y_min, y_max = terrain.extent
    points = np.stack([rng.uniform(x_min, x_max, 300), rng.uniform(y_min, y_max, 300)], axis=-1)
    only_floor = np.array([1, 0, 0, 0, 0, 0], dtype=np.uint8)  # geom group 0: the robot's geoms are in 2 and 3
    hit, hits, ray, top = np.zeros(1, dtype=np.int32), [], [], 5.0
    for x, y in points:
        ray.append(top - mujoco.mj_ray(model, data, np.array([x, y, top]), np.array([0.0, 0.0, -1.0]), only_floor,
                                       1, -1, hit))
        hits.append(int(hit[0]))
    # the rays land on the heightfield and on the boxes, and the ground is the higher of the two everywhere
    assert set(model.geom_type[hits].tolist()) == {mujoco.mjtGeom.mjGEOM_HFIELD, mujoco.mjtGeom.mjGEOM_BOX}
    np.testing.assert_allclose(ray, terrain.ground_height(points), atol=1e-6)


def test_terrain_settings_refuse_what_cannot_be_built():
    for settings, message in (
            (dict(horizontal_scale=0.03), "terrain.horizontal_scale: 0.03 m does not divide tile_size 4.0 m"),
            (dict(proportions={"lava": 1.0}), "terrain.proportions: unknown terrain type 'lava'"),
            (dict(proportions={"rough": 0.0}), "expected a share > 0"),
            (dict(sizes={"rough": (0.1, 0.05)}), "rough: expected low <= high"),
            (dict(sizes={"rough": (0.0, 1.0)}), "expected sizes up to 0.3 m"),
            (dict(proportions={"blocks": 1.0}, sizes={}), "sizes.blocks: missing")):
        with pytest.raises(ConfigError, match=message):
            TerrainConfig(**settings)


def test_terrain_specs_give_one_terrain_at_one_size():
    slope = parse_terrain("slope:15")
    assert slope.enabled and slope.levels == 1 and slope.column_types() == ["slope_up", "slope_down"]
    assert slope.sizes == {"slope_up": (15.0, 15.0), "slope_down": (15.0, 15.0)}
    assert parse_terrain("steps:0.06").column_types() == ["stairs_up", "stairs_down"]
    assert parse_terrain("rough:0.05").sizes == {"rough": (0.05, 0.05)}
    assert parse_terrain("blocks:0.06") == fixed_terrain("blocks", 0.06)
    assert not parse_terrain("flat").enabled


def test_a_terrain_file_holds_a_table_alone_or_as_a_config_section(tmp_path):
    alone, section, broken = tmp_path / "alone.yaml", tmp_path / "config.yaml", tmp_path / "broken.yaml"
    alone.write_text("levels: 2\ncolumns: 1\nproportions: {rough: 1.0}\nsizes: {rough: [0.02, 0.04]}\n")
    section.write_text("env: {num_envs: 4}\nterrain: {levels: 3}\n")
    broken.write_text("levels: two\n")
    assert parse_terrain(str(alone)).column_types() == ["rough"]
    assert parse_terrain(str(section)).levels == 3 and parse_terrain(str(section)).enabled
    with pytest.raises(TerrainSpecError, match=r"broken.yaml: terrain.levels: "):
        parse_terrain(str(broken))


@pytest.mark.parametrize("text, message", [
    ("rough:0", "expected rough:SIZE with SIZE in (0, 0.3] m, got 'rough:0'"),
    ("slope:abc", "expected slope:SIZE with SIZE in (0, 40] deg"),
    ("steps:nan", "expected steps:SIZE"),
    ("ice:1", "expected flat, rough:H"),
    ("/no/such/terrain.yaml", "expected flat, rough:H"),
])
def test_bad_terrain_specs_say_what_was_expected(text, message):
    with pytest.raises(TerrainSpecError) as caught:
        parse_terrain(text)
    assert message in str(caught.value) and "\n" not in str(caught.value)


def test_the_flat_tiles_are_boxes_and_the_heightfield_spans_only_the_other_tiles():
    cfg = TerrainConfig(enabled=True, levels=2, columns=7, tile_size=2.0, border=0.5,
                        proportions=dict.fromkeys(terms.TERRAIN_TABLE, 1.0))
    terrain = build_terrain(cfg)
    model = terrain_model_spec(str(load_robot().mjcf_path), terrain).compile()
    floor = model.geom("floor")
    assert floor.type[0] == mujoco.mjtGeom.mjGEOM_HFIELD
    heightfield_types = [c for c, name in enumerate(terrain.column_types) if not terms.TERRAIN_TABLE[name].boxes]
    assert heightfield_types == [3, 4, 5, 6]   # rough, the slopes and the blocks, side by side in the table's order
    # columns run along y: the heightfield covers those three columns and one sample each side, no more
    half_y = model.hfield_size[0][1]
    y_min, y_max = floor.pos[1] - half_y, floor.pos[1] + half_y
    assert y_min == pytest.approx(3 * 2.0 - 1.0 - 1.5 * cfg.horizontal_scale)
    assert y_max == pytest.approx(6 * 2.0 + 1.0 + 1.5 * cfg.horizontal_scale)
    boxes = [g for g in range(model.ngeom) if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX
             and model.geom_bodyid[g] == 0]
    assert len(boxes) == len(terrain.boxes()) > 4 * cfg.levels   # stairs in rings, not one box a tile
    assert (model.geom_contype[boxes] == floor.contype).all() and (model.geom_conaffinity[boxes] == 0).all()


def test_a_terrain_of_boxes_alone_has_no_heightfield():
    model = terrain_model_spec(str(load_robot().mjcf_path), build_terrain(fixed_terrain("steps", 0.06))).compile()
    assert model.nhfield == 0 and model.geom("floor").type[0] == mujoco.mjtGeom.mjGEOM_BOX

