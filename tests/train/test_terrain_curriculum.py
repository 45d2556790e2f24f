"""Training on terrain: legged_gym's level rule, starts on the tiles, heights over the ground under the robot,
levels kept by checkpoints, and a short training whose curriculum moves."""

import csv
import math

import mujoco
import numpy as np
import pytest
import torch
import yaml

from hiwalk.robot import load_robot
from hiwalk.terrain.config import TerrainConfig
from hiwalk.terrain.layout import build_terrain
from hiwalk.train.config import ConfigError, apply_overrides, preset
from hiwalk.train.env import HiWalkEnv
from hiwalk.train.runner import load_config, train
from hiwalk.train.terrain_curriculum import TerrainCurriculum, spread_columns

ROBOT = load_robot()
SMALL = TerrainConfig(enabled=True, tile_size=2.0, horizontal_scale=0.1, levels=4, columns=2, border=1.0,
                      proportions={"flat": 1.0, "stairs_down": 1.0}, sizes={"stairs_down": (0.02, 0.08)},
                      start_levels=4, promote_distance=1.0, demote_share=0.5)


def curriculum(num_envs: int, cfg: TerrainConfig = SMALL, seed: int = 0) -> TerrainCurriculum:
    return TerrainCurriculum(cfg, build_terrain(cfg), num_envs, torch.device("cpu"),
                             torch.Generator().manual_seed(seed))


def test_the_environments_share_the_types_by_proportion_interleaved_whatever_the_columns():
    cfg = TerrainConfig(enabled=True, columns=4, proportions={"flat": 0.1, "rough": 0.6, "blocks": 0.3})
    assert cfg.column_types() == ["flat", "rough", "rough", "blocks"]
    assert cfg.column_shares() == pytest.approx([0.1, 0.3, 0.3, 0.3])
    columns = spread_columns(cfg.column_shares(), 1000, torch.device("cpu"))
    np.testing.assert_allclose(torch.bincount(columns).numpy() / 1000, [0.1, 0.3, 0.3, 0.3], atol=0.005)
    for start in (0, 137, 500):   # any run of 40 ids holds every column, about in proportion
        window = torch.bincount(columns[start:start + 40], minlength=4).numpy() / 40
        np.testing.assert_allclose(window, [0.1, 0.3, 0.3, 0.3], atol=0.06)
    assert spread_columns([0.5, 0.5], 2, torch.device("cpu")).tolist() == [0, 1]


def test_far_walkers_move_up_short_ones_down_and_the_top_spills_to_any_level():
    terrain = curriculum(5)
    terrain.levels[:] = torch.tensor([1, 1, 1, 0, 3])
    everyone = torch.arange(5)
    start = terrain.spawn(everyone)[:, :2]
    heading_x = torch.tensor([[1.0, 0.0, 0.0, 0.0]]).expand(5, 4)
    for _ in range(80):   # 1.6 s of 1 m/s forward along +x: 1.6 m commanded
        terrain.advance(heading_x, torch.tensor([[1.0, 0.0]]).expand(5, 2), 0.02)
    walked = torch.tensor([1.2, 0.9, 0.7, 0.1, 1.5])   # m along +x
    terrain.update(everyone, start + torch.stack([walked, torch.zeros(5)], dim=-1))
    # up (>= 1 m); kept (1 m > 0.9 >= half of 1.6 m); down (< 0.8 m); the bottom stays; past the top: anywhere
    assert terrain.levels[:4].tolist() == [2, 1, 0, 0]
    assert 0 <= int(terrain.levels[4]) < SMALL.levels


def test_the_commanded_distance_follows_the_robots_heading():
    terrain = curriculum(2)
    everyone = torch.arange(2)
    start = terrain.spawn(everyone)[:, :2]
    half_turn = math.pi / 2  # yaw 90 deg: forward is +y
    quat = torch.tensor([[1.0, 0.0, 0.0, 0.0], [math.cos(half_turn / 2), 0.0, 0.0, math.sin(half_turn / 2)]])
    for _ in range(100):
        terrain.advance(quat, torch.tensor([[0.0, 0.5], [0.5, 0.0]]), 0.02)   # 1 m each: sideways, forward
    terrain.levels[:] = 1
    # both went 0.4 m where 1 m was asked: too short, whatever the direction the command named
    terrain.update(everyone, start + torch.tensor([[0.0, 0.4], [0.0, 0.4]]))
    assert terrain.levels.tolist() == [0, 0]


def test_starts_lie_on_the_robots_tiles_above_the_ground():
    terrain = curriculum(8)
    ids = torch.arange(8)
    start = terrain.spawn(ids)
    centres = torch.as_tensor(terrain.map.centres, dtype=torch.float32)[terrain.levels, terrain.columns]
    assert torch.linalg.vector_norm(start[:, :2] - centres[:, :2], dim=-1).max() <= SMALL.spawn_radius[1] + 1e-6
    assert (start[:, 2] >= terrain.ground_height(start[:, :2]) - 1e-6).all()


def test_levels_round_trip_through_the_checkpoint_state_for_any_env_count():
    trained = curriculum(3)
    trained.levels[:] = torch.tensor([3, 0, 2])
    more = curriculum(5, TerrainConfig(**{**SMALL.__dict__, "levels": 3}))
    more.load_state(trained.state())
    assert more.levels.tolist() == [2, 0, 2, 2, 0]   # in turn, clamped to this config's top


def terrain_env(num_envs: int = 4, **terrain: object) -> HiWalkEnv:
    cfg = preset("default")
    cfg.env.num_envs, cfg.env.num_threads = num_envs, 1
    cfg.randomization.enabled = False
    cfg.terrain = TerrainConfig(**{**SMALL.__dict__, **terrain})
    return HiWalkEnv(cfg, ROBOT, seed=0)


def test_clearance_and_base_height_are_measured_over_the_ground_under_them():
    env = terrain_env(4, levels=1, sizes={"stairs_down": (0.08, 0.08)}, spawn_radius=(0.45, 0.45))
    for _ in range(10):
        env.step(torch.zeros(4, 14))
    state = env._measure().state
    model, data = env.backend.model, mujoco.MjData(env.backend.model)
    mujoco.mj_forward(model, data)
    only_floor, hit = np.array([1, 0, 0, 0, 0, 0], dtype=np.uint8), np.zeros(1, dtype=np.int32)

    def ground(x: float, y: float) -> float:   # MuJoCo's own ray on the heightfield
        return 5.0 - mujoco.mj_ray(model, data, np.array([x, y, 5.0]), np.array([0.0, 0.0, -1.0]), only_floor, 1,
                                   -1, hit)

    qpos, soles = env.backend.read("qpos"), env.backend.read("site_xpos", env._index.sites[:2])
    on_stairs = env.terrain.columns == 1
    assert on_stairs.any() and (env.terrain.map.centres[0, 1, 2] > 0.07)
    for i in range(4):
        assert abs(float(state.base_height[i]) - (float(qpos[i, 2]) - ground(*qpos[i, :2].tolist()))) < 1e-5
        for foot in range(2):
            over = float(soles[i, foot, 2]) - ground(*soles[i, foot, :2].tolist())
            assert abs(float(state.foot_pos[i, foot, 2]) - over) < 1e-5
    # standing on the stairs' platform, 8 cm up: clearance and height as on the flat tile
    assert float(qpos[on_stairs, 2].min()) > 0.46 + 0.07
    torch.testing.assert_close(state.base_height[on_stairs], state.base_height[~on_stairs], atol=0.01, rtol=0)


def test_a_short_training_on_terrain_moves_levels_and_a_resume_keeps_them(tmp_path):
    """Tiny sizes: 4 robots, 0.2 s episodes, a promotion at 1 mm from the start (any step counts)."""
    settings = ["env.num_envs=4", "env.num_threads=1", "env.episode_length_s=0.2", "runner.num_steps_per_env=8",
                "runner.max_iterations=3", "runner.save_interval=1", "algorithm.num_mini_batches=2",
                "algorithm.num_learning_epochs=1", "runner.logger=csv", "model.arch=mlp",
                "terrain.enabled=true", "terrain.tile_size=2.0", "terrain.horizontal_scale=0.1", "terrain.levels=6",
                "terrain.columns=2", "terrain.border=1.0", "terrain.start_levels=1", "terrain.promote_distance=0.001",
                "terrain.demote_share=0.0"]
    cfg = apply_overrides(preset("default"), settings)
    run_dir = tmp_path / "run"
    runner = train(cfg, ROBOT, run_dir, lambda cfg, robot, seed: HiWalkEnv(cfg, robot, seed=seed))
    levels = runner.env.terrain.levels.clone()
    assert levels.min() >= 1   # every robot started on level 0 and has been promoted at least once
    with (run_dir / "metrics.csv").open() as f:
        logged = [float(row["value"]) for row in csv.DictReader(f) if row["tag"].endswith("/env/terrain_level")]
    assert logged and max(logged) > 0
    saved = torch.load(run_dir / "model_2.pt", weights_only=True)["infos"]["curriculum"]["terrain_level"]
    torch.testing.assert_close(saved, levels)
    resumed = train(cfg, ROBOT, run_dir, lambda cfg, robot, seed: HiWalkEnv(cfg, robot, seed=seed), resume=True)
    torch.testing.assert_close(resumed.env.terrain.levels, levels)


def test_a_run_from_before_the_terrain_resumes_on_the_plane_and_a_cut_terrain_section_is_refused(tmp_path):
    data = preset("default").to_dict()
    del data["terrain"]
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(data))
    assert load_config(tmp_path).terrain == TerrainConfig()   # off
    data["terrain"] = {"enabled": True}
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match=r"config.yaml: terrain.tile_size: missing"):
        load_config(tmp_path)
    data["terrain"] = TerrainConfig(enabled=True, levels=3).table()   # what a v7 run's config.yaml holds
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(data))
    assert load_config(tmp_path).terrain.levels == 3
