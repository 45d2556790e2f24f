"""torch's intra-op threads while training: every core while the learner has them to itself, half once it does not.

Physics (MuJoCo's own threads) and the network take turns, so on an idle machine the learner can use every core:
on 2 cores, 2 torch threads make an iteration 1.44x faster than 1. On a shared machine OpenMP threads that wait
for a descheduled sibling make the learner 3-16x slower at every core's worth of threads, and far less at half
(docs/training.md, "Threads"). `LearnerThreads` starts at every core unless the machine is already busy, and steps
down to half for the rest of the session once the learner's time per iteration stays well above what it was.
"""

from __future__ import annotations

import os
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import torch


class LearnerThreads:
    """The learner's thread count, stepped down from `full` to `shared` (for good) when its time per iteration
    exceeds `slowdown` x its reference for `patience` iterations in a row. The reference is the median of the
    `reference_iterations` iterations after the first `settle` of the session."""

    def __init__(self, full: int, shared: int, *, settle: int = 3, reference_iterations: int = 5,
                 slowdown: float = 2.0, patience: int = 2,
                 set_threads: Callable[[int], None] | None = None) -> None:
        self.threads = full
        self.shared = shared
        self.settle = settle
        self.reference_iterations = reference_iterations
        self.slowdown = slowdown
        self.patience = patience
        self._set_threads = set_threads or torch.set_num_threads
        self._seen: list[float] = []
        self.reference: float | None = None
        self._slow_in_a_row = 0
        self._set_threads(full)

    def observe(self, learn_seconds: float) -> str | None:
        """Take one iteration's learning time; a line saying so when it steps down, else None."""
        if self.threads <= self.shared:
            return None
        if self.reference is None:
            self._seen.append(learn_seconds)
            if len(self._seen) == self.settle + self.reference_iterations:
                self.reference = statistics.median(self._seen[self.settle:])
            return None
        self._slow_in_a_row = self._slow_in_a_row + 1 if learn_seconds > self.slowdown * self.reference else 0
        if self._slow_in_a_row < self.patience:
            return None
        full, self.threads = self.threads, self.shared
        self._set_threads(self.shared)
        return (f"learning took {learn_seconds:.2f} s an iteration against {self.reference:.2f} s before: other "
                f"processes share the cores, so torch threads {full} -> {self.shared} for the rest of the session")


def learner_threads(requested: int) -> LearnerThreads | None:
    """`requested` > 0: that many threads, fixed (None). 0: every core this process may use, or half of them
    from the start on a machine already busy, governed. Busy is more than half a core's worth of other work: at
    every core, OpenMP waits at each parallel region for the one thread another process holds off its core."""
    cores = len(os.sched_getaffinity(0))
    if requested > 0 or cores < 2:
        torch.set_num_threads(requested if requested > 0 else 1)
        return None
    shared = cores // 2
    return LearnerThreads(shared if busy_cores() > 0.5 else cores, shared)


def busy_cores(seconds: float = 0.5, stat: Path = Path("/proc/stat")) -> float:
    """How many cores' worth of CPU the machine spends outside idle over the next `seconds` (this process
    waits meanwhile); the 1-minute load average where /proc/stat is not there to read."""
    def busy_and_total() -> tuple[int, int, int]:
        lines = stat.read_text().splitlines()
        ticks = [int(field) for field in lines[0].split()[1:9]]   # user .. steal; guest time is in user's
        cpus = sum(line.startswith("cpu") and line[3:4].isdigit() for line in lines)
        return sum(ticks) - ticks[3] - ticks[4], sum(ticks), cpus   # less idle and iowait

    try:
        busy_before, total_before, _ = busy_and_total()
        time.sleep(seconds)
        busy_after, total_after, cpus = busy_and_total()
    except (OSError, ValueError, IndexError):
        return os.getloadavg()[0]
    return cpus * (busy_after - busy_before) / max(total_after - total_before, 1)
