"""Each environment's place on the terrain: its tile (level, column), where its episode started, how far its
commands asked it to go, and legged_gym's terrain curriculum over the levels.

An environment keeps its column (type) for the whole run and moves between levels: an episode that ends
`promote_distance` or farther from its start moves it a level up (one past the top lands on a random level, as
in legged_gym, so the top levels do not fill up), one that ends nearer than `demote_share` of the distance its
commands asked for moves it a level down. The commanded distance is the commands' velocities integrated along the
robot's own heading, so a turning command asks for less than its speed times the time. Vectorised over
environments; no per-environment Python.
"""

from __future__ import annotations

import torch

from hiwalk.terrain.config import TerrainConfig
from hiwalk.terrain.layout import TerrainMap, build_terrain, ground_height

SPAWN_FOOTPRINT = 0.15  # m: a start is lifted to the highest ground within this of its point, so no sole starts in it
GOLDEN = (5 ** 0.5 - 1) / 2


def spread_columns(shares: list[float], num_envs: int, device: torch.device) -> torch.Tensor:
    """(num_envs,) the column of each environment: columns in proportion to `shares`, interleaved over the
    environment ids (environment i takes the column its point (i + 1/2) x golden ratio mod 1 falls in), so that
    any run of ids covers the types about in proportion."""
    edges = torch.cumsum(torch.tensor(shares, dtype=torch.float64), dim=0)
    points = torch.remainder((torch.arange(num_envs, dtype=torch.float64) + 0.5) * GOLDEN, 1.0)
    return torch.searchsorted(edges, points, right=True).clamp(max=len(shares) - 1).to(device)


class TerrainCurriculum:
    def __init__(self, cfg: TerrainConfig, terrain: TerrainMap, num_envs: int, device: torch.device,
                 generator: torch.Generator) -> None:
        self.cfg, self.map = cfg, terrain
        self._device, self._generator = device, generator
        self._field = torch.as_tensor(terrain.field_heights, dtype=torch.float32, device=device)
        self._tops = torch.as_tensor(terrain.box_tops, dtype=torch.float32, device=device)
        self._centres = torch.as_tensor(terrain.centres, dtype=torch.float32, device=device)
        self.num_levels = cfg.levels
        self.levels = torch.randint(0, min(cfg.start_levels, cfg.levels), (num_envs,), device=device,
                                    generator=generator)
        self.columns = spread_columns(cfg.column_shares(), num_envs, device)
        self._start_xy = torch.zeros(num_envs, 2, device=device)
        self._commanded_xy = torch.zeros(num_envs, 2, device=device)

    @classmethod
    def of(cls, cfg: TerrainConfig, num_envs: int, device: torch.device, generator: torch.Generator
           ) -> TerrainCurriculum | None:
        """The curriculum over `cfg`'s terrain, None when the terrain is off (hi.xml's plane)."""
        return cls(cfg, build_terrain(cfg), num_envs, device, generator) if cfg.enabled else None

    def ground_height(self, xy: torch.Tensor) -> torch.Tensor:
        """The ground height (...,) under world points (..., 2)."""
        return ground_height(torch, self._field, self._tops, self.map.corner, self.map.scale, xy)

    def spawn(self, env_ids: torch.Tensor) -> torch.Tensor:
        """(k, 3) where these environments start: their tile's centre, moved by a random spawn_radius in a random
        direction, on the highest ground within SPAWN_FOOTPRINT of that point. They start their episode there."""
        k = env_ids.numel()
        low, high = self.cfg.spawn_radius
        radius = low + (high - low) * torch.rand(k, device=self._device, generator=self._generator)
        angle = 2.0 * torch.pi * torch.rand(k, device=self._device, generator=self._generator)
        xy = self._centres[self.levels[env_ids], self.columns[env_ids], :2] \
            + radius[:, None] * torch.stack([angle.cos(), angle.sin()], dim=-1)
        around = torch.tensor([[0.0, 0.0], [1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]],
                              device=self._device) * SPAWN_FOOTPRINT
        ground = self.ground_height(xy[:, None, :] + around).amax(dim=1)
        self._start_xy[env_ids] = xy
        self._commanded_xy[env_ids] = 0.0
        return torch.cat([xy, ground[:, None]], dim=-1)

    def advance(self, base_quat: torch.Tensor, command_xy: torch.Tensor, dt: float) -> None:
        """Integrate one policy step of the commanded planar velocity (base frame) along each robot's heading."""
        w, x, y, z = base_quat.unbind(-1)
        yaw = torch.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
        cos, sin = yaw.cos(), yaw.sin()
        vx, vy = command_xy[:, 0], command_xy[:, 1]
        self._commanded_xy += dt * torch.stack([cos * vx - sin * vy, sin * vx + cos * vy], dim=-1)

    def update(self, env_ids: torch.Tensor, base_xy: torch.Tensor) -> None:
        """legged_gym's rule for the environments whose episodes end, base_xy (k, 2) where they ended."""
        walked = torch.linalg.vector_norm(base_xy - self._start_xy[env_ids], dim=-1)
        commanded = torch.linalg.vector_norm(self._commanded_xy[env_ids], dim=-1)
        up = walked >= self.cfg.promote_distance
        down = (walked < self.cfg.demote_share * commanded) & ~up
        level = self.levels[env_ids] + up.long() - down.long()
        beyond_top = level >= self.num_levels
        anywhere = torch.randint(0, self.num_levels, (env_ids.numel(),), device=self._device,
                                 generator=self._generator)
        self.levels[env_ids] = torch.where(beyond_top, anywhere, level.clamp(min=0))

    def mean_level(self) -> float:
        return float(self.levels.float().mean())

    def state(self) -> dict[str, torch.Tensor]:
        """The levels, for a checkpoint."""
        return {"terrain_level": self.levels.detach().cpu().clone()}

    def load_state(self, state: dict[str, torch.Tensor]) -> None:
        """Take saved levels back: another environment count reuses them in turn; levels beyond this config's
        top are clamped to it."""
        saved = state["terrain_level"].to(self._device).long()
        n = self.levels.numel()
        tiled = saved[torch.arange(n, device=self._device) % saved.numel()]
        self.levels.copy_(tiled.clamp(0, self.num_levels - 1))


def over_ground(terrain: TerrainCurriculum | None, base_pos: torch.Tensor, foot_pos: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor]:
    """The base's height (N,) over the ground under it and the feet's positions (N, 2, 3) with z over the ground
    under each: the terrain's ground, or hi.xml's plane at z = 0 without one."""
    if terrain is None:
        return base_pos[:, 2], foot_pos
    feet_z = foot_pos[..., 2] - terrain.ground_height(foot_pos[..., :2])
    return base_pos[:, 2] - terrain.ground_height(base_pos[:, :2]), \
        torch.cat([foot_pos[..., :2], feet_z[..., None]], dim=-1)
