"""The MuJoCo Warp backend on the terrain's heightfield against MuJoCo's CPU batch, on Warp's CPU device: robots
started on bumps, stairs, a slope and blocks hold their pose; both must keep them standing alike, on the same
total contact force."""

import pytest
import torch

pytest.importorskip("mujoco_warp", reason="MuJoCo Warp not installed: pip install 'hiwalk[gpu]'")

from hiwalk.robot import load_robot
from hiwalk.terrain.config import TerrainConfig
from hiwalk.train.backend import MujocoBatchBackend
from hiwalk.train.config import RandomizationConfig, TrainConfig, control_timing
from hiwalk.train.env import DERIVED_FIELDS
from hiwalk.train.randomization import DomainRandomizer, simulation_model
from hiwalk.train.terrain_curriculum import TerrainCurriculum
from hiwalk.train.warp_backend import MujocoWarpBackend

ROBOT = load_robot()
WORLDS = 4
# the training's sample spacing; one column per type, the hardest level
TERRAIN = TerrainConfig(enabled=True, tile_size=2.0, levels=1, columns=4, border=1.0,
                        proportions={"rough": 1.0, "stairs_up": 1.0, "slope_down": 1.0, "blocks": 1.0},
                        sizes={"rough": (0.05, 0.05), "stairs_up": (0.06, 0.06), "slope_down": (15.0, 15.0),
                               "blocks": (0.06, 0.06)}, spawn_radius=(0.6, 0.6))


@pytest.fixture(scope="module")
def on_terrain():
    cfg = TrainConfig(terrain=TERRAIN, randomization=RandomizationConfig(enabled=False))
    timing = control_timing(cfg.env, ROBOT)
    curriculum = TerrainCurriculum.of(TERRAIN, WORLDS, torch.device("cpu"), torch.Generator().manual_seed(0))
    model = simulation_model(ROBOT, cfg.randomization, timing.physics_timestep, curriculum.map)
    warp = MujocoWarpBackend(model, WORLDS, "cpu", DERIVED_FIELDS)
    batch = MujocoBatchBackend(model, WORLDS, 1, "cpu", DERIVED_FIELDS)
    everyone = torch.arange(WORLDS)
    start = curriculum.spawn(everyone).double()   # 0.6 m out: on each tile's bumps, steps, slope and blocks
    held = None
    for backend in (warp, batch):
        randomizer = DomainRandomizer(cfg.randomization, ROBOT, backend, timing.policy_dt, torch.Generator())
        qpos, qvel = randomizer.initial_state(everyone)
        qpos[:, 0:3] += start
        actuated = [int(model.jnt_qposadr[model.actuator_trnid[a, 0]]) for a in range(model.nu)]
        held = qpos[:, actuated].clone()
        backend.reset(everyone, qpos, qvel, held)
    return warp, batch, held, timing


def test_robots_held_on_the_heightfield_stand_alike(on_terrain):
    """Half a second holding the pose. Measured: base heights within 3.7 mm, joints within 0.026 rad, bases
    within 9 mm horizontally, the mean vertical contact force within 2 %; not the plane's 1e-3 m and 1e-2 m/s
    (velocities differ by 0.03-0.2 m/s from the first policy step on bumps and block edges, where the two
    engines' contact sets differ; docs/training.md, "MuJoCo Warp's heightfield")."""
    warp, batch, held, timing = on_terrain
    support = {}
    for _ in range(round(0.5 / timing.policy_dt)):
        for backend in (warp, batch):
            backend.set_ctrl(held.float())
            backend.step(timing.decimation)
            support[backend] = support.get(backend, 0.0) + backend.read("cfrc_ext")[:, 1:, 5].sum(dim=1)
        assert float((warp.read("qpos")[:, 2] - batch.read("qpos")[:, 2]).abs().max()) < 0.01
        assert float((warp.read("qpos")[:, 7:] - batch.read("qpos")[:, 7:]).abs().max()) < 0.05
    assert float((warp.read("qpos")[:, :2] - batch.read("qpos")[:, :2]).abs().max()) < 0.02
    torch.testing.assert_close(support[warp], support[batch], rtol=0.05, atol=0.0)
    assert not warp.unstable().any()
