"""hiwalk-sysid: identify the motors (armature, damping, friction loss, gain, delay per motor model) from the run
folders of a hung robot's excitation (hiwalk-deploy --excite) or of walking runs, with mujoco.sysid; writes
identified.yaml and report.png (docs/sysid.md)."""

from __future__ import annotations

import logging
import sys
from pathlib import Path

from hiwalk.cli_args import (
    OneLineParser,
    add_robot_option,
    add_verbosity,
    checked,
    has_extra,
    load_command_robot,
    parse_command_line,
    positive_int,
    positive_seconds,
)

log = logging.getLogger("hiwalk.sysid.cli")
TERM_CHOICES = ("armature", "damping", "frictionloss", "gain", "delay")  # FIT_TERMS' names, without loading MuJoCo


def _terms(text: str) -> tuple[str, ...]:
    terms = tuple(t.strip() for t in text.split(",") if t.strip())
    unknown = [t for t in terms if t not in TERM_CHOICES]
    if unknown or not terms:
        raise ValueError(f"expected a comma-separated subset of {', '.join(TERM_CHOICES)}, got {text!r}")
    return terms


def parser() -> OneLineParser:
    """hiwalk-sysid's arguments."""
    p = OneLineParser(prog="hiwalk-sysid", description=__doc__.split(":", 1)[1].strip())
    p.add_argument("runs", nargs="+", type=Path, metavar="RUN",
                   help="hiwalk-deploy run folders: a hung robot's excitations (--excite) or walking runs")
    add_robot_option(p)
    p.add_argument("--out", type=Path, help="where identified.yaml and report.png go (default: the first RUN/sysid)")
    p.add_argument("--terms", type=checked(_terms, lambda v: True, "terms"), default=TERM_CHOICES,
                   help=f"what to fit, per motor model (default all: {','.join(TERM_CHOICES)})")
    p.add_argument("--physics-dt", type=positive_seconds, default=0.001,
                   help="the simulation's step: the motors' PD rate as the fit models it (the mock's step)")
    p.add_argument("--seconds", type=positive_seconds, help="use only the first SECONDS of each run")
    p.add_argument("--warm-start", type=positive_seconds, default=5.0,
                   help="excitation runs: seconds of each run the fit first converges on, before refining on all of it")
    p.add_argument("--iterations", type=positive_int, default=1,
                   help="excitation runs: optimiser iterations on all of the data after the warm start (which comes "
                        "most of the way)")
    return add_verbosity(p)


def main(argv: list[str] | None = None) -> int:
    """hiwalk-sysid: fit, write identified.yaml and report.png, print where."""
    p = parser()
    args = parse_command_line(p, argv)
    if not has_extra(p, "sysid"):
        return 2
    robot = load_command_robot(p, args.robot)  # the description and everything after the arguments
    if robot is None:
        return 2
    from hiwalk.sysid.runs import RunError, is_excitation, read_segment, read_walking

    try:
        kinds = {run: is_excitation(run) for run in args.runs}
        if len(set(kinds.values())) > 1:
            walking = next(run for run, excited in kinds.items() if not excited)
            raise RunError(f"{walking}: a walking run among excitation runs: fit each kind on its own")
        walking_fit = not next(iter(kinds.values()))
        reader = read_walking if walking_fit else read_segment
        segments = [reader(run, robot).window(args.seconds) for run in args.runs]
    except RunError as error:
        log.error(f"hiwalk-sysid: {error}")
        return 2
    stale = [s.name for s in segments if s.description_hash != robot.description_hash]
    if stale:
        log.error(f"hiwalk-sysid: run {stale[0]} was recorded with another robot description (hash differs from "
                  f"{args.robot}'s)")
        return 2
    out = args.out or args.runs[0] / "sysid"
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        log.error(f"hiwalk-sysid: --out {out}: cannot make it ({error})")
        return 2
    from hiwalk.sysid.parameters import TERMS  # MuJoCo loads here, after the arguments
    from hiwalk.sysid.report import IDENTIFIED_FILE, REPORT_FILE, write_identified

    seconds = sum(s.times[-1] - s.times[0] for s in segments)
    log.info(f"hiwalk-sysid: fitting {', '.join(args.terms)} per motor model to {seconds:.0f} s of "
             f"{len(segments)} {'walking' if walking_fit else 'excitation'} run(s)")
    runs = [str(r) for r in args.runs]
    if walking_fit:
        from hiwalk.sysid.report import walking_record, write_walking_report
        from hiwalk.sysid.walking_fit import NotObservableError, identify_walking

        try:
            fit = identify_walking(robot, segments, physics_dt=args.physics_dt, terms=args.terms)
        except NotObservableError as error:
            log.error(f"hiwalk-sysid: {error}")
            return 2
        record = walking_record(fit, robot, runs, args.physics_dt)
        write_walking_report(out / REPORT_FILE, fit, robot)
    else:
        from hiwalk.sysid.identify import identify
        from hiwalk.sysid.report import identified_record, write_report

        progress = sys.stderr if args.log_level <= logging.DEBUG else None
        fit = identify(robot, segments, physics_dt=args.physics_dt, terms=args.terms, warm_start_s=args.warm_start,
                       refine_iters=args.iterations, progress=progress)
        record = identified_record(fit, robot, runs, args.physics_dt)
        write_report(out / REPORT_FILE, fit, robot)
    write_identified(out / IDENTIFIED_FILE, record)
    for model, values in fit.values.items():
        log.info(f"  {model}: " + ", ".join(f"{k} {v:.5g} ± {fit.intervals[model][k]:.2g} {TERMS[k].unit}".rstrip()
                                           for k, v in values.items() if k in args.terms))
    where = f"in {fit.seconds:.0f} s ({fit.cpu_seconds:.0f} s of CPU); {out / IDENTIFIED_FILE}, {out / REPORT_FILE}"
    if walking_fit:
        rms = record["identification"]["torque_rms_nm"]
        log.info(f"hiwalk-sysid: torque imbalance RMS over the contact-free cycles {rms['before']:.4f} -> "
                 f"{rms['after']:.4f} N m {where}")
    else:
        rms = record["identification"]["position_rms_rad"]
        log.info(f"hiwalk-sysid: position RMS {rms['before'] * 1e3:.3f} -> {rms['after'] * 1e3:.3f} mrad "
                 f"({rms['before'] / max(rms['after'], 1e-12):.1f}x) {where}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
