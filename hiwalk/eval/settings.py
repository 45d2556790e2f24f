"""hiwalk-eval's choices and defaults as plain values: the command line offers them without loading the settings'
schema (`EvalConfig`, eval/config.py, which takes its defaults from here) or anything heavier."""

from __future__ import annotations

from dataclasses import dataclass

TRIALS = ("random", "push", "coordination", "grid", "standing", "terrain")
RANDOMIZATION_LEVELS = ("train", "off")
GAIT_SETTLE_S = 2.0  # the gait is scored this long after walking starts


@dataclass(frozen=True)
class EvalDefaults:
    episodes: int = 100
    episode_s: float = 20.0
    seed: int = 1000  # held out: training uses 0..
    randomization: str = "train"
    push_speed: float = 1.0
    walk_speed: float = 0.4
    grid_s: float = 10.0
    terrain_s: float = 10.0


DEFAULTS = EvalDefaults()
