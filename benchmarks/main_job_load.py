"""The README's main job (`hiwalk-deploy --can vcan0 --mock --command policies/demo_commands.yaml --duration 65`)
beside busy loops, with the real-time settings and without them, in turns in one run.

    .venv/bin/python benchmarks/main_job_load.py [--sessions 10] [--hogs 2] [--duration 65]
                                                 [--baseline-sessions N] [--runs DIR]

Each round runs the job as the README gives it (robot.yaml's SCHED_FIFO priority, memory locked) and, in the first
`--baseline-sessions` rounds, again with `--realtime-priority 0` (the default scheduler), so both see the same
machine. Printed per session: the setting,
exit code, deadline misses, the loop's own cycle jitter p50 / p99 / max (ms: how far each cycle's start was from
its slot) and the session's ending message; then per setting how many ended as planned (exit 0) and the jitter
p99 over its sessions (median / max). With `--hogs 2` on 2 cores every core is busy.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

from cpu_hogs import cpu_hogs  # beside this script

from hiwalk.cli_args import OneLineParser, non_negative_int, positive_int, positive_seconds
from hiwalk.deploy.telemetry import read_meta

SCRIPTS = Path(sysconfig.get_path("scripts"))
DEMO = Path(__file__).resolve().parent.parent / "policies" / "demo_commands.yaml"
SETTINGS = {"real-time": [], "default scheduler": ["--realtime-priority", "0"]}


def one_session(setting: str, duration: float, runs: Path) -> tuple[int, dict]:
    """The main job once: its exit code and its meta.json (empty when it wrote no run folder)."""
    done = subprocess.run([str(SCRIPTS / "hiwalk-deploy"), "--can", "vcan0", "--mock", "--command", str(DEMO),
                           "--duration", str(duration), "--runs", str(runs), "-q", *SETTINGS[setting]],
                          capture_output=True, text=True, check=False)
    folders = sorted(runs.iterdir()) if runs.is_dir() else []
    meta = read_meta(folders[-1]) if folders else {"message": done.stderr.strip()[-200:]}
    return done.returncode, meta


def main(argv: list[str] | None = None) -> int:
    parser = OneLineParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sessions", type=positive_int, default=10, help="sessions per setting (default 10)")
    parser.add_argument("--baseline-sessions", type=non_negative_int,
                        help="sessions with the default scheduler (default: as many; each runs far behind the wall "
                             "clock beside busy loops, so minutes long)")
    parser.add_argument("--hogs", type=non_negative_int, default=2, help="busy loops beside the job (default 2)")
    parser.add_argument("--duration", type=positive_seconds, default=65.0, help="seconds per session (default 65)")
    parser.add_argument("--runs", type=Path, help="keep the sessions' run folders here (default: deleted)")
    args = parser.parse_args(argv)
    baseline = args.sessions if args.baseline_sessions is None else args.baseline_sessions
    runs = {"real-time": args.sessions, "default scheduler": min(baseline, args.sessions)}
    planned = dict.fromkeys(SETTINGS, 0)
    jitter: dict[str, list[float]] = {setting: [] for setting in SETTINGS}
    print(f"{args.sessions} rounds of the main job ({args.duration:g} s), {args.hogs} CPU hogs beside it, "
          f"{os.cpu_count()} cores")
    with cpu_hogs(args.hogs), tempfile.TemporaryDirectory() as scratch:
        folder = args.runs or Path(scratch)
        for index in range(args.sessions):
            for setting in SETTINGS if index < baseline else ("real-time",):
                code, meta = one_session(setting, args.duration, folder / f"{setting}-{index}")
                timing = meta.get("timing") or {}
                planned[setting] += code == 0
                if "jitter_p99_ms" in timing:
                    jitter[setting].append(timing["jitter_p99_ms"])
                print(f"{index:>3}  {setting:<17}  exit {code:>3}  misses {timing.get('deadline_misses', '-'):>5}  "
                      f"jitter {timing.get('jitter_p50_ms', float('nan')):.3f} / "
                      f"{timing.get('jitter_p99_ms', float('nan')):.3f} / "
                      f"{timing.get('jitter_max_ms', float('nan')):.3f} ms  {meta.get('message')}", flush=True)
    for setting in SETTINGS:
        p99 = jitter[setting]
        spread = f"{statistics.median(p99):.3f} / {max(p99):.3f} ms" if p99 else "-"
        print(f"{setting}: {planned[setting]} of {runs[setting]} exit 0; jitter p99 median / max {spread}")
    print(f"load average {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
