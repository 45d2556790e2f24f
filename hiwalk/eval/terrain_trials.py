"""The terrain trial: an exported policy walking and standing on ground that is not flat, against the floors.

Each terrain is one batch (hiwalk.eval.trials' `_Trials.run`) on a `--terrain` spec of the floor's size: robots
start at the centres of 8 m tiles (`fixed_terrain`; under the training randomisation in random headings) and
hold one of four commands for `terrain_s` seconds, `episodes` robots each:

    survival   forward 0.4 m/s, backward 0.3, sideways 0.3, turning 0.5 rad/s on bumps up to 5 cm, 0.4 m blocks
               up to 6 cm, stairs of 6 cm up and down, pyramids of 15 deg up and down  -> share that did not fall
    tracking   the same commands on 10 deg slopes and 5 cm bumps -> the random trial's tracking errors
    standing   a zero command for 10 s on a 10 deg slope, robots starting 1.5 m from a pyramid's centre (on
               its faces, facing anywhere) -> drift speed after the first second, falls
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from hiwalk.eval.metrics import fall_rate, steps_of, tracking_metrics
from hiwalk.eval.rollout import hold_commands
from hiwalk.terrain.config import TerrainConfig, fixed_terrain


class TrialBatches(Protocol):
    """What the terrain trial uses of hiwalk.eval.trials' shared trial state (`_Trials`), named here so that the
    two modules do not import each other."""

    cfg: Any  # EvalConfig: episodes, terrain_s
    metadata: Any  # PolicyMetadata: cycle_time
    dt: float

    def run(self, robots: int, seconds: float, seed_offset: int, commands: dict[str, Any] | None = None,
            command: Any = None, effort: bool = False, terrain: dict[str, Any] | None = None) -> tuple[Any, Any]:
        """`robots` robots for `seconds` on `terrain`: the env and its Rollout."""

    def held(self, seconds: float) -> dict[str, Any]:
        """Command settings under which the trial alone sets every command."""

SURVIVAL_TERRAINS = {"rough": ("rough", 0.05), "blocks": ("blocks", 0.06), "steps": ("steps", 0.06),
                     "slope": ("slope", 15.0)}
TRACKING_TERRAINS = {"rough5": ("rough", 0.05), "slope10": ("slope", 10.0)}
TERRAIN_COMMANDS = {"forward": (0.4, 0.0, 0.0), "backward": (-0.3, 0.0, 0.0), "sideways": (0.0, 0.3, 0.0),
                    "turning": (0.0, 0.0, 0.5)}
STAND_SLOPE_DEG = 10.0
STAND_S = 10.0
STAND_SETTLE_S = 1.0      # the drop onto the slope from the upright start is left out of the drift
STAND_RADIUS = 1.5        # m from the pyramid's centre: on a face, past the 0.5 m platform at any direction

TERRAIN_FLOORS: dict[str, tuple[float | None, float | None]] = {
    **{f"terrain_survival_{name}": (0.95, None) for name in SURVIVAL_TERRAINS},
    **{f"{name}_{axis}": (None, bound) for name in TRACKING_TERRAINS
       for axis, bound in (("vx_tracking_error", 0.1), ("yaw_rate_tracking_error", 0.15))},
    "slope_stand_drift_speed": (None, 0.05),
    "slope_stand_fall_rate": (None, 0.0),
}


def walk_on(trials: TrialBatches, terrain: TerrainConfig, seed_offset: int) -> tuple[dict[str, float], dict[str, Any]]:
    """Every command of TERRAIN_COMMANDS, `episodes` robots each, on `terrain`: survival, per command and in all,
    and the tracking errors over the batch."""
    seconds, n = trials.cfg.terrain_s, trials.cfg.episodes
    names = list(TERRAIN_COMMANDS)
    commands = np.repeat(np.array([TERRAIN_COMMANDS[name] for name in names]), n, axis=0)
    _, data = trials.run(len(commands), seconds, seed_offset, commands=trials.held(seconds),
                         command=lambda env: hold_commands(env, lambda k: commands), terrain=terrain.table())
    by_command = {name: 1.0 - fall_rate(data.fell[i * n:(i + 1) * n]) for i, name in enumerate(names)}
    metrics = {"survival": 1.0 - fall_rate(data.fell), **tracking_metrics(data, trials.metadata.cycle_time)}
    return metrics, {"survival_by_command": by_command, "falls": int(data.fell.sum()), "robots": len(commands),
                     "seconds": data.time[-1]}


def stand_on_slope(trials: TrialBatches, seed_offset: int) -> tuple[dict[str, float], dict[str, Any]]:
    """A zero command for STAND_S on STAND_SLOPE_DEG pyramids, robots starting on the faces."""
    terrain = fixed_terrain("slope", STAND_SLOPE_DEG, spawn_radius=(STAND_RADIUS, STAND_RADIUS))
    n, dt = trials.cfg.episodes, trials.dt
    _, data = trials.run(n, STAND_S, seed_offset, commands=trials.held(STAND_S),
                         command=lambda env: hold_commands(env, lambda k: np.zeros((n, 3))),
                         terrain=terrain.table())
    assert data.base_xy is not None
    settle = steps_of(STAND_SETTLE_S, dt)
    standing = np.flatnonzero(~data.fell)
    shift = np.linalg.norm(data.base_xy[-1, standing] - data.base_xy[settle - 1, standing], axis=-1)
    drift = shift / (data.time[-1] - data.time[settle - 1])
    metrics = {"slope_stand_fall_rate": fall_rate(data.fell),
               "slope_stand_drift_speed": float(drift.mean()) if drift.size else float("nan")}
    return metrics, {"slope_deg": STAND_SLOPE_DEG, "seconds": data.time[-1], "robots": n,
                     "falls": int(data.fell.sum()), "worst_drift_speed": float(drift.max()) if drift.size else None}


def terrain_trial(trials: TrialBatches) -> tuple[dict[str, float], dict[str, Any]]:
    """Survival on each terrain at the floor's size, tracking on 10 deg slopes and 5 cm bumps, standing on a
    10 deg slope. The runs are shared: the 5 cm bumps are walked once, for both."""
    metrics: dict[str, float] = {}
    details: dict[str, Any] = {"commands": {name: list(c) for name, c in TERRAIN_COMMANDS.items()},
                               "robots_per_command": trials.cfg.episodes}
    runs = {("survival", name): spec for name, spec in SURVIVAL_TERRAINS.items()}
    runs.update({("tracking", name): spec for name, spec in TRACKING_TERRAINS.items()})
    done: dict[tuple[str, float], tuple[dict[str, float], dict[str, Any]]] = {}
    for offset, ((kind, name), spec) in enumerate(runs.items()):
        if spec not in done:
            done[spec] = walk_on(trials, fixed_terrain(*spec), 10 + offset)
            details[f"{spec[0]}:{spec[1]:g}"] = done[spec][1]
        result = done[spec][0]
        if kind == "survival":
            metrics[f"terrain_survival_{name}"] = result["survival"]
        else:
            metrics[f"{name}_vx_tracking_error"] = result["vx_tracking_error"]
            metrics[f"{name}_yaw_rate_tracking_error"] = result["yaw_rate_tracking_error"]
    stand, details["slope_stand"] = stand_on_slope(trials, 20)
    return {**metrics, **stand}, details
