"""How long every hiwalk console script takes to print its --help, and which heavy libraries it loads to do it.

    .venv/bin/python benchmarks/cli_startup.py [--runs 5]

Each script is the installed executable (the environment's bin folder, as a user types it), run --runs times in
a fresh process; the table gives the median and the range of the wall time, the median CPU time (user + system)
of the process, its largest resident memory, and the heavy libraries that one more run with Python's import
profiler saw loaded. The targets: under 0.3 s each on a quiet machine (best of the runs), and under 40 MB for
hiwalk-deploy, whose --help an operator asks for on the robot's small ARM board: heavy imports belong after
argument parsing.
Both times count the interpreter's own start; wall time also grows when other work shares the CPU, which CPU
time does not (much): on a loaded machine read the CPU column.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import sysconfig
import time
from importlib.metadata import distribution
from pathlib import Path

HEAVY = ("torch", "tensordict", "rsl_rl", "mujoco", "pinocchio", "onnxruntime", "onnx", "can", "matplotlib",
         "pydantic", "numpy")
TARGET_S = 0.3
TARGET_MB = 40.0


def console_scripts() -> dict[str, Path]:
    """hiwalk's console scripts by name, each as the executable the environment installed."""
    folder = Path(sysconfig.get_path("scripts"))
    return {ep.name: folder / ep.name
            for ep in sorted(distribution("hiwalk").entry_points, key=lambda ep: ep.name)
            if ep.group == "console_scripts"}


def help_time(executable: Path) -> tuple[float, float, float]:
    """Wall and CPU seconds and the resident megabytes of one `executable --help`."""
    start = time.perf_counter()
    process = subprocess.Popen([str(executable), "--help"], stdout=subprocess.DEVNULL)
    _, status, usage = os.wait4(process.pid, 0)
    wall = time.perf_counter() - start
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"cli_startup.py: {executable} --help failed")
    return wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024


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
    print(f"{'script':<16} {'wall s':>7} {'best':>6} {'max':>6} {'cpu s':>6} {'MB':>5}  heavy imports   "
          f"({args.runs} runs each, medians)")
    best = {}
    for name, executable in scripts.items():
        walls, cpus, megabytes = zip(*(help_time(executable) for _ in range(args.runs)), strict=True)
        best[name] = min(walls)
        heavy = ", ".join(heavy_imports(executable)) or "none"
        flags = "" if best[name] < TARGET_S else f"  over {TARGET_S:g} s"
        if name == "hiwalk-deploy" and max(megabytes) >= TARGET_MB:
            flags += f"  over {TARGET_MB:g} MB"
        print(f"{name:<16} {statistics.median(walls):>7.2f} {best[name]:>6.2f} {max(walls):>6.2f} "
              f"{statistics.median(cpus):>6.2f} {max(megabytes):>5.0f}  {heavy}{flags}")
    slowest = max(best, key=best.__getitem__)
    print(f"slowest best-of-{args.runs}: {best[slowest]:.2f} s ({slowest}); load average {os.getloadavg()[0]:.2f} "
          f"on {os.cpu_count()} cores")
    return 0


if __name__ == "__main__":
    sys.exit(main())
