"""The two-process rehearsal (README: `hiwalk-mock --interface udp_multicast --can P &` then `hiwalk-deploy
--interface udp_multicast --can P`) with and without the real-time settings, on this machine as it is.

    .venv/bin/python benchmarks/udp_realtime.py [--sessions 3] [--seconds 20] [--command policies/demo_commands.yaml]

Each session: a fresh hiwalk-mock and hiwalk-deploy, both at `--realtime-priority 0` (the default scheduler) or
both at robot.yaml's priority (SCHED_FIFO, memory locked: deploy/realtime.py). Printed per setting: how the
sessions ended (exit codes), and from each run's meta.json the per-cycle request, receive and flush p50 / p99
(ms), deadline misses and replies lost. The profile of the earlier failures: the per-cycle figures are the
processes waiting for a core (request 7.8, receive 11.4, flush 7.9 ms p50 at load 1), not python-can's UDP
transport, whose own cost is tens of microseconds a frame (docs/log/2026-12-22-operator-world.md).
"""

from __future__ import annotations

import argparse
import json
import os
import random
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


def session(priority: int | None, seconds: float, command: str, runs: Path) -> dict:
    port = str(random.randrange(20000, 60000, 4))
    rt = [] if priority is None else ["--realtime-priority", str(priority)]
    mock = subprocess.Popen([str(BIN / "hiwalk-mock"), "--interface", "udp_multicast", "--can", port, *rt],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(5.0)  # MuJoCo loads; the mock then waits for a host
        folder = runs / f"{len(list(runs.iterdir())) if runs.exists() else 0}"
        deploy = subprocess.run([str(BIN / "hiwalk-deploy"), "--interface", "udp_multicast", "--can", port,
                                 "--command", command, "--duration", str(seconds), "--runs", str(folder), *rt],
                                capture_output=True, text=True, timeout=seconds + 120)
    finally:
        mock.terminate()
        mock.wait(timeout=30)
    [run] = folder.iterdir()
    meta = json.loads((run / "meta.json").read_text())
    return {"code": deploy.returncode, "timing": meta.get("timing", {}), "lost": meta.get("bus_stats", {}).get("lost"),
            "realtime": (meta.get("realtime") or {}).get("scheduler"), "message": meta.get("message")}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--sessions", type=int, default=3)
    p.add_argument("--seconds", type=float, default=20.0, help="--duration of each deploy")
    p.add_argument("--command", default=str(REPO / "policies" / "demo_commands.yaml"))
    args = p.parse_args(argv)
    print(f"two-process UDP rehearsal, {args.sessions} session(s) of --duration {args.seconds:g} s per setting; "
          f"load {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print("| setting | exit codes | request p50 / p99 ms | receive p50 / p99 ms | flush p50 / p99 ms | "
          "deadline misses | replies lost |\n|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as scratch:
        for label, priority in (("default scheduler", 0), ("SCHED_FIFO (robot.yaml), memory locked", None)):
            results = [session(priority, args.seconds, args.command, Path(scratch) / label.split()[0])
                       for _ in range(args.sessions)]

            def figure(name: str, results: list[dict] = results) -> str:
                p50 = [r["timing"].get(f"{name}_p50_ms") for r in results if r["timing"].get(f"{name}_p50_ms")]
                p99 = [r["timing"].get(f"{name}_p99_ms") for r in results if r["timing"].get(f"{name}_p99_ms")]
                return f"{statistics.median(p50):.1f} / {max(p99):.1f}" if p50 else "-"

            misses = [r["timing"].get("deadline_misses", 0) for r in results]
            print(f"| {label} | {', '.join(str(r['code']) for r in results)} | {figure('request')} | "
                  f"{figure('receive')} | {figure('flush')} | {sum(misses)} | "
                  f"{sum(r['lost'] or 0 for r in results)} |", flush=True)
            for r in results:
                if r["code"]:
                    print(f"  exit {r['code']}: {r['message']}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
