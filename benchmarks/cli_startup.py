"""How long every hiwalk console script takes to print its --help, and which heavy libraries it loads to do it.

    .venv/bin/python benchmarks/cli_startup.py [--runs 5]

Each script is the installed executable (the environment's bin folder, as a user types it), run --runs times in
a fresh process; the table gives the median and the range of the wall time, the median CPU time (user + system)
of the process, and the heavy libraries (torch, tensordict, rsl_rl, mujoco, matplotlib) that one more run with
Python's import profiler saw loaded. The target is under 1 s each: heavy imports belong after argument parsing.
Both times count the interpreter's own start; wall time also grows when other work shares the CPU, which CPU
time does not (much): on a loaded machine read the CPU column.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import sysconfig
import time
from importlib.metadata import distribution
from pathlib import Path

HEAVY = ("torch", "tensordict", "rsl_rl", "mujoco", "matplotlib")
TARGET_S = 1.0


def console_scripts() -> dict[str, Path]:
    """hiwalk's console scripts by name, each as the executable the environment installed."""
    folder = Path(sysconfig.get_path("scripts"))
    return {ep.name: folder / ep.name
            for ep in sorted(distribution("hiwalk").entry_points, key=lambda ep: ep.name)
            if ep.group == "console_scripts"}


def help_time(executable: Path) -> tuple[float, float]:
    """Wall and CPU seconds of one `executable --help`."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run([str(executable), "--help"], check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime


def heavy_imports(executable: Path) -> list[str]:
    """The heavy top-level packages a --help run imports (python -X importtime's report, on stderr)."""
    report = subprocess.run([str(executable), "--help"], check=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONPROFILEIMPORTTIME": "1"}).stderr
    loaded = {line.rsplit("|", 1)[-1].strip() for line in report.splitlines() if line.startswith("import time:")}
    return [name for name in HEAVY if name in loaded]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", type=int, default=5, help="timed runs per script (default 5)")
    args = parser.parse_args(argv)
    if args.runs < 1:
        parser.error(f"--runs: expected an integer >= 1, got {args.runs}")
    scripts = console_scripts()
    if not scripts:
        parser.exit(1, "cli_startup.py: hiwalk is not installed in this environment (no console scripts)\n")
    print(f"{'script':<16} {'wall s':>7} {'min':>6} {'max':>6} {'cpu s':>6}  heavy imports   "
          f"({args.runs} runs each, medians)")
    medians = {}
    for name, executable in scripts.items():
        walls, cpus = zip(*(help_time(executable) for _ in range(args.runs)), strict=True)
        medians[name] = statistics.median(walls)
        heavy = ", ".join(heavy_imports(executable)) or "none"
        flag = "" if medians[name] < TARGET_S else f"  over {TARGET_S:g} s"
        print(f"{name:<16} {medians[name]:>7.2f} {min(walls):>6.2f} {max(walls):>6.2f} "
              f"{statistics.median(cpus):>6.2f}  {heavy}{flag}")
    slowest = max(medians, key=medians.__getitem__)
    print(f"slowest median: {medians[slowest]:.2f} s ({slowest}); load average {os.getloadavg()[0]:.2f} "
          f"on {os.cpu_count()} cores")
    return 0


if __name__ == "__main__":
    sys.exit(main())
