"""hiwalk-eval: score an exported policy in batched simulation, or a deploy run folder, against the floors.

    hiwalk-eval POLICY [--episodes N] [--seconds S] [--grid-episodes N] [--grid-seconds S] [--seed K]
                [--randomization train|off] [--trials random push coordination grid standing terrain]
                [--terrain SPEC] [--terrain-seconds S] [--output DIR]
    hiwalk-eval --run RUN_FOLDER [--output DIR]

Prints a table (metric, value, floor, pass), the command grid and the push curve, and writes DIR/eval.json and PNG
plots (default DIR: <policy stem>_eval/ beside a policy in a training run, else runs/eval/<policy stem>/; for a
deploy run, RUN_FOLDER/eval/). Exit 0 when the evaluation ran, whatever it found; 2 on bad input (one line naming
the file or option).
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
from pathlib import Path

from hiwalk.cli_args import (
    OneLineParser,
    add_robot_option,
    add_verbosity,
    checked,
    finite_speed,
    has_extra,
    non_negative_int,
    parse_command_line,
    positive_int,
    positive_seconds,
)
from hiwalk.eval.errors import user_errors
from hiwalk.eval.settings import DEFAULTS, GAIT_SETTLE_S, RANDOMIZATION_LEVELS, TRIALS
from hiwalk.outputs import default_output
from hiwalk.terrain.option import SPEC_HELP, terrain_option

# The settings' schema (pydantic), the run reader, the policy, the simulation and the plots load in main(),
# after the arguments.

grid_seconds = checked(float, lambda v: math.isfinite(v) and v > GAIT_SETTLE_S,
                       f"a number of seconds > {GAIT_SETTLE_S:g} (the settling time)")


log = logging.getLogger("hiwalk.eval.cli")  # by name: the module also runs as __main__
def parser() -> OneLineParser:
    """hiwalk-eval's arguments."""
    p = OneLineParser(prog="hiwalk-eval", description=__doc__.split("\n")[0].split(": ", 1)[1],
                      formatter_class=argparse.RawDescriptionHelpFormatter,
                      epilog="\n".join(__doc__.split("\n")[1:]))
    p.add_argument("policy", nargs="?", type=Path, help="an exported ONNX policy")
    p.add_argument("--run", type=Path, metavar="RUN_FOLDER", help="score a deploy run folder instead")
    defaults = DEFAULTS
    p.add_argument("--episodes", type=positive_int, default=defaults.episodes,
                   help=f"robots per trial, run as one batch (default {defaults.episodes})")
    p.add_argument("--seconds", type=positive_seconds, default=defaults.episode_s,
                   help=f"length of the random-command and coordination trials (default {defaults.episode_s:g})")
    p.add_argument("--seed", type=non_negative_int, default=defaults.seed,
                   help=f"seed of the trials (default {defaults.seed}, held out from training's)")
    p.add_argument("--randomization", choices=RANDOMIZATION_LEVELS, default=defaults.randomization,
                   help="train: the training ranges; off: the nominal robot (default train)")
    p.add_argument("--push-speed", type=finite_speed, default=defaults.push_speed,
                   help=f"the push push_survival scores, m/s added to the base (default {defaults.push_speed:g}); "
                        "the push curve adds 0.5 to 1.5")
    p.add_argument("--walk-speed", type=finite_speed, default=defaults.walk_speed,
                   help=f"push, coordination and standing trials: forward command in m/s (default "
                        f"{defaults.walk_speed:g})")
    p.add_argument("--grid-episodes", type=positive_int, default=None,
                   help="command grid: robots per point (default: a fifth of --episodes, at least 1)")
    p.add_argument("--grid-seconds", type=grid_seconds, default=defaults.grid_s,
                   help=f"command grid: how long each command is held (default {defaults.grid_s:g})")
    p.add_argument("--trials", nargs="+", choices=TRIALS, default=list(TRIALS), metavar="TRIAL",
                   help=f"the trials to run (default all: {' '.join(TRIALS)})")
    p.add_argument("--terrain", type=terrain_option, metavar="SPEC",
                   help=f"ground of the random, push, coordination, grid and standing trials: {SPEC_HELP} "
                        "(default flat)")
    p.add_argument("--terrain-seconds", type=grid_seconds, default=defaults.terrain_s,
                   help=f"terrain trial: how long each command is held (default {defaults.terrain_s:g})")
    p.add_argument("--output", type=Path, metavar="DIR", help="where eval.json and the plots go")
    add_robot_option(p)
    return add_verbosity(p)


def main(argv: list[str] | None = None) -> int:
    """hiwalk-eval: score a policy in simulation, or a deploy run folder, against the floors."""
    p = parser()
    args = parse_command_line(p, argv)
    if (args.policy is None) == (args.run is None):
        p.error("give either POLICY (an .onnx file) or --run RUN_FOLDER")
    if args.policy is not None and not has_extra(p, "train"):  # a run folder needs numpy only
        p.exit(2)
    from hiwalk.deploy.telemetry import read_run, run_notes
    from hiwalk.eval.report import (
        evaluate_run,
        format_grid,
        format_push_curve,
        format_table,
        write_plots,
        write_report,
    )

    try:
        if args.run is not None:
            meta, cycles, _ = read_run(args.run)  # every file whole, each cycle field as wide as meta.json says
            report = evaluate_run(args.run)
            for note in run_notes(meta, cycles):  # first: a score of a run that died or never walked misleads
                log.warning(f"hiwalk-eval: {args.run}: {note}")
            output = args.output or args.run / "eval"
        else:
            from hiwalk.eval.config import EvalConfig

            cfg = EvalConfig(episodes=args.episodes, episode_s=args.seconds, seed=args.seed,
                             randomization=args.randomization, push_speed=args.push_speed,
                             walk_speed=args.walk_speed, grid_episodes=args.grid_episodes,
                             grid_s=args.grid_seconds, trials=tuple(t for t in TRIALS if t in args.trials),
                             terrain=args.terrain if args.terrain is not None and args.terrain.enabled else None,
                             terrain_s=args.terrain_seconds)
            from hiwalk.eval.trials import evaluate
            from hiwalk.robot import load_robot

            report = evaluate(args.policy, cfg, load_robot(args.robot))
            output = args.output or default_output(args.policy, "eval")
    except user_errors() as exc:
        p.exit(2, f"hiwalk-eval: error: {exc}\n")
    try:
        written = [write_report(report, output), *write_plots(report, output)]
    except OSError as exc:
        p.exit(2, f"hiwalk-eval: error: --output {output}: cannot write there ({exc.strerror or exc})\n")
    log.info("\n\n".join(text for text in (format_table(report), format_grid(report), format_push_curve(report))
                      if text))
    log.info("\n".join(str(path) for path in written))
    return 0


if __name__ == "__main__":
    sys.exit(main())
