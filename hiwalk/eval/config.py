"""What hiwalk-eval runs (`EvalConfig`: robots, lengths, seed, physics, trials), apart from the trials that run
it, so that the command line reads its defaults without loading onnxruntime, MuJoCo or torch."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from hiwalk.eval.errors import EvalError
from hiwalk.eval.settings import DEFAULTS, GAIT_SETTLE_S, RANDOMIZATION_LEVELS, TRIALS
from hiwalk.terrain.config import TerrainConfig
from hiwalk.train.sections import Integer, Number, section


@section("eval", EvalError)
class EvalConfig:
    """What hiwalk-eval runs: how many robots, for how long, on which seed and physics, and which trials."""

    episodes: Integer = Field(DEFAULTS.episodes, ge=1, description="robots per trial (the push trial: per push speed)")
    episode_s: Number = Field(DEFAULTS.episode_s, gt=0, description="s, the random-command and coordination trials")
    seed: Integer = Field(DEFAULTS.seed, ge=0, description="held-out seeds: training uses 0..")
    randomization: Literal[RANDOMIZATION_LEVELS] = Field(DEFAULTS.randomization,
                                                         description="training ranges, or the nominal model")
    push_speed: Number = Field(DEFAULTS.push_speed, ge=0, description="m/s, the push that push_survival scores")
    walk_speed: Number = Field(DEFAULTS.walk_speed, description="m/s, the push, coordination and standing trials")
    grid_episodes: Integer | None = Field(None, ge=1, description="robots per grid point; None: episodes // 5")
    grid_s: Number = Field(DEFAULTS.grid_s, gt=GAIT_SETTLE_S,
                           description="s each grid command is held, scored after settling")
    trials: tuple[Literal[TRIALS], ...] = Field(TRIALS, min_length=1, description="the trials to run")
    terrain: TerrainConfig | None = Field(None, description="ground of the first five trials; None: the plane")
    terrain_s: Number = Field(DEFAULTS.terrain_s, gt=GAIT_SETTLE_S, description="s, each command of the terrain trial")

    @property
    def robots_per_grid_point(self) -> int:
        return self.grid_episodes if self.grid_episodes is not None else max(1, self.episodes // 5)
