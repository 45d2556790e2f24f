"""The two-process rehearsal as the README gives it: `hiwalk-mock` in its own process on python-can's UDP bus,
`hiwalk-deploy` in another, each session on fresh ports; how each session ended.

    .venv/bin/python benchmarks/udp_rehearsal.py [--sessions 10] [--command policies/demo_commands.yaml]
                                                 [--duration 65] [--hogs 0] [--realtime-priority 0..98] [--runs DIR]

Both processes run in real time on the wall clock, so the figures depend on the machine and on what else it runs
(`--hogs N` starts N busy loops beside them); this is why the rehearsal lives here and not in the test suite.
`--realtime-priority` is given to both (0: the default scheduler; without it, robot.yaml's SCHED_FIFO priority
with memory locked, deploy/realtime.py). Printed per session: exit code, the share of motor replies lost and of
late cycles, receive p50 / p99 (ms), the session's own ending message; then how many of the sessions ended as
planned (exit 0) and the load average. The profile of the failures before the real-time settings: per cycle the
processes waited for a core (request 7.8, receive 11.4, flush 7.9 ms p50 at load 1), not for python-can's UDP
transport, whose own cost is tens of microseconds a frame (docs/log/2026-12-22-operator-world.md).
"""

from __future__ import annotations

import math
import os
import random
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

from cpu_hogs import cpu_hogs  # beside this script

from hiwalk.cli_args import OneLineParser, non_negative_int, positive_int, positive_seconds
from hiwalk.deploy.telemetry import read_cycles, read_meta
from hiwalk.robot import load_robot

SCRIPTS = Path(sysconfig.get_path("scripts"))
DEMO = Path(__file__).resolve().parent.parent / "policies" / "demo_commands.yaml"


def one_session(index: int, command: str, duration: float, folder: Path,
                realtime: list[str]) -> tuple[int | None, str]:
    """One mock process and one deploy process on fresh UDP ports: the deploy's exit code and the session's
    line of the table."""
    ports = len(load_robot().can.ports)
    first_port = str(random.Random().randrange(20000, 60000, ports))
    runs = folder / f"session{index}"
    mock = subprocess.Popen([str(SCRIPTS / "hiwalk-mock"), "--interface", "udp_multicast", "--can", first_port,
                             "--seconds", str(duration + 60), *realtime], stdout=subprocess.PIPE, text=True)
    try:
        said = []
        for line in mock.stdout or ():  # its real-time line first, then the one that says it listens
            said.append(line.strip())
            if "answering on udp_multicast" in line:
                break
        else:
            return None, f"{index:>3}  the mock did not start: {' / '.join(said)!r}"
        deploy = subprocess.run([str(SCRIPTS / "hiwalk-deploy"), "--interface", "udp_multicast", "--can", first_port,
                                 "--command", command, "--duration", str(duration), "--runs", str(runs), "-q",
                                 *realtime],
                                capture_output=True, text=True, check=False)
    finally:
        mock.terminate()
        mock_said = (mock.communicate(timeout=30)[0] or "").strip().splitlines()
    folders = list(runs.iterdir()) if runs.is_dir() else []
    if not folders:
        return deploy.returncode, (f"{index:>3}  exit {deploy.returncode}: no run folder "
                                   f"({deploy.stderr.strip()[-200:]})")
    meta = read_meta(folders[0])
    cycles = read_cycles(folders[0])
    n_cycles = max(len(cycles["time"]), 1)
    lost = meta["bus_stats"]["lost"] / (n_cycles * len(load_robot().joints))
    late = float(cycles["missed"].mean())
    timing = meta.get("timing", {})
    receive = f"{timing.get('receive_p50_ms', math.nan):.1f} / {timing.get('receive_p99_ms', math.nan):.1f}"
    return deploy.returncode, (f"{index:>3}  exit {deploy.returncode:>3}  lost {lost:6.2%}  late {late:6.2%}  "
                               f"receive {receive} ms  {meta['message']}"
                               + ("" if deploy.returncode == 0 else f"  [{mock_said[-1] if mock_said else ''}]"))


def main(argv: list[str] | None = None) -> int:
    parser = OneLineParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sessions", type=positive_int, default=10, help="sessions to run (default 10)")
    parser.add_argument("--command", default=str(DEMO), help="hiwalk-deploy --command (default: the demo script)")
    parser.add_argument("--duration", type=positive_seconds, default=65.0, help="seconds per session (default 65)")
    parser.add_argument("--hogs", type=non_negative_int, default=0, help="busy loops beside the two processes")
    parser.add_argument("--realtime-priority", type=int, choices=range(99), metavar="0..98",
                        help="both processes' SCHED_FIFO priority (0: the default scheduler; default robot.yaml's)")
    parser.add_argument("--runs", type=Path, help="keep the sessions' run folders here (default: deleted)")
    args = parser.parse_args(argv)
    realtime = [] if args.realtime_priority is None else ["--realtime-priority", str(args.realtime_priority)]
    planned = 0
    with cpu_hogs(args.hogs), tempfile.TemporaryDirectory() as scratch:
        folder = args.runs or Path(scratch)
        print(f"{args.sessions} sessions of {args.duration:g} s, {args.hogs} CPU hogs beside them, "
              f"realtime priority {args.realtime_priority if realtime else 'robot.yaml'}")
        for index in range(args.sessions):
            code, line = one_session(index, args.command, args.duration, folder, realtime)
            planned += code == 0
            print(line, flush=True)
    print(f"{planned} of {args.sessions} ended as planned; load average {os.getloadavg()[0]:.2f} "
          f"on {os.cpu_count()} cores")
    return 0


if __name__ == "__main__":
    sys.exit(main())
