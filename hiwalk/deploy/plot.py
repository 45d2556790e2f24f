"""hiwalk-plot RUN: PNG plots of a deploy run folder (written into RUN/plots/).

    joints.png         target vs measured position of each policy joint, states shaded
    torques.png        measured torque and the safety layer's estimate
    orientation.png    base roll, pitch, yaw from the IMU, and the tilt against its trip threshold
    arm_leg_phase.png  shoulder pitch against the opposite hip pitch while walking (arm-leg coordination)
    timing.png         the loop's own work, bus send and receive, and the tick lateness per cycle
"""

from __future__ import annotations

import logging
import sys
from pathlib import Path

from hiwalk.cli_args import OneLineParser, add_verbosity, configure_logging

log = logging.getLogger("hiwalk.deploy.plot")  # by name: the module also runs as __main__


def main(argv: list[str] | None = None) -> int:
    """hiwalk-plot: the PNG plots of a deploy run folder, written to its plots/ folder."""
    parser = OneLineParser(prog="hiwalk-plot", description="PNG plots of a deploy run folder.")
    parser.add_argument("run", type=Path, help="a run folder, e.g. runs/deploy/20250101-120000")
    add_verbosity(parser)
    args = parser.parse_args(argv)
    configure_logging(args.log_level)
    from hiwalk.deploy.run_plots import PlotError, plot_run  # numpy and matplotlib, after the arguments

    try:
        paths = plot_run(args.run)
    except PlotError as exc:
        log.error(f"hiwalk-plot: {exc}")
        return 2
    except OSError as exc:
        log.error(f"hiwalk-plot: {args.run / 'plots'}: cannot write the plots ({exc.strerror or exc})")
        return 2
    log.info("\n".join(str(p) for p in paths))
    return 0


if __name__ == "__main__":
    sys.exit(main())
