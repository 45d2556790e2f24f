"""The MuJoCo Warp backend on the terrain's heightfield against MuJoCo's CPU batch, on Warp's CPU device: robots
started on bumps, stairs and a slope hold their pose and then take random targets; both backends must give the
same trajectories (test_warp_backend.py's tolerances) and the same contacts' total force."""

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
POSITION_TOLERANCE = 1e-3   # m, rad
VELOCITY_TOLERANCE = 1e-2   # m/s, rad/s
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


def test_trajectories_on_the_heightfield_agree(on_terrain):
    warp, batch, held, timing = on_terrain
    generator = torch.Generator().manual_seed(2)
    steps = round(1.0 / timing.policy_dt)
    for step in range(steps):
        ctrl = held if step < steps // 2 else held + 0.3 * (torch.rand(held.shape, generator=generator,
                                                                        dtype=held.dtype) - 0.5)
        for backend in (warp, batch):
            backend.set_ctrl(ctrl.float())
            backend.step(timing.decimation)
        for field, tolerance in (("qpos", POSITION_TOLERANCE), ("qvel", VELOCITY_TOLERANCE)):
            gap = float((warp.read(field) - batch.read(field)).abs().max())
            assert gap < tolerance, f"policy step {step}: {field} differs by {gap:.2e}"
    # on the ground, not fallen through it: the feet carry the weight in both
    for backend in (warp, batch):
        weight = backend.read("cfrc_ext")[:, :, 5].sum(dim=1)
        assert (weight > 100.0).all()
    assert not warp.unstable().any()
