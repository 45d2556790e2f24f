"""Real-time scheduling for a session on the wall clock: SCHED_FIFO, locked memory, optionally one core.

On the robot the control loop shares an ARM board with everything else; under the default scheduler any busy
process can hold the core past a deadline. `acquire` asks the kernel for each setting in turn and keeps what
it grants: SCHED_FIFO at robot.yaml's `control.realtime_priority` (or --realtime-priority), `mlockall` (no
page fault in the loop: MCL_CURRENT | MCL_FUTURE) and, with --cpu, the process pinned to that core. Where the
kernel refuses (no CAP_SYS_NICE, RLIMIT_RTPRIO or RLIMIT_MEMLOCK too low: docs/deploy.md says what to set) the
session runs on without it and one line says what it runs with. `release` gives everything back (a test or a
benchmark process goes on under its own settings). Lockstep sessions ask for none of it: they keep no time.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
from dataclasses import dataclass, field
from typing import Any

MCL_CURRENT, MCL_FUTURE = 1, 2  # <sys/mman.h>


@dataclass(frozen=True)
class RealtimeRequest:
    priority: int  # SCHED_FIFO priority 1..99; 0: keep the default scheduler
    cpu: int | None = None  # pin the process to this core; None: wherever the kernel runs it
    lock_memory: bool = True


@dataclass
class RealtimeGrant:
    """What the kernel granted (for meta.json and the start line) and what `release` restores."""

    scheduler: str = "SCHED_OTHER"
    priority: int = 0
    memory_locked: bool = False
    cpus: list[int] | None = None  # the cores the process may run on, None: not pinned
    refused: list[str] = field(default_factory=list)  # one reason per setting the kernel refused
    _previous_policy: tuple[int, int] | None = None
    _previous_cpus: set[int] | None = None

    def record(self) -> dict[str, Any]:
        return {"scheduler": self.scheduler, "priority": self.priority, "memory_locked": self.memory_locked,
                "cpus": self.cpus, "refused": self.refused}

    def line(self) -> str:
        """One line: what the session runs with, and why not more."""
        scheduler = f"{self.scheduler} priority {self.priority}" if self.priority else self.scheduler
        parts = [scheduler, "memory locked" if self.memory_locked else "memory not locked",
                 f"on cpu {','.join(map(str, self.cpus))}" if self.cpus is not None else "on any cpu"]
        refused = f" (refused: {'; '.join(self.refused)})" if self.refused else ""
        return f"real time: {', '.join(parts)}{refused}"


def _libc() -> ctypes.CDLL:
    return ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)


def acquire(request: RealtimeRequest) -> RealtimeGrant:
    """Ask for each setting of `request`; never raises for a refusal (it is recorded in the grant)."""
    grant = RealtimeGrant()
    if request.cpu is not None:
        try:
            previous = os.sched_getaffinity(0)
            os.sched_setaffinity(0, {request.cpu})
            grant._previous_cpus, grant.cpus = previous, [request.cpu]
        except OSError as exc:
            grant.refused.append(f"cpu {request.cpu}: {exc.strerror}")
    if request.priority:
        try:
            previous_policy = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(request.priority))
            grant._previous_policy = previous_policy
            grant.scheduler, grant.priority = "SCHED_FIFO", request.priority
        except OSError as exc:
            grant.refused.append(f"SCHED_FIFO {request.priority}: {exc.strerror} (limits.conf rtprio, or "
                                 f"CAP_SYS_NICE)")
    if request.lock_memory and request.priority:
        libc = _libc()
        if libc.mlockall(MCL_CURRENT | MCL_FUTURE) == 0:
            grant.memory_locked = True
        else:
            grant.refused.append(f"mlockall: {os.strerror(ctypes.get_errno())} (limits.conf memlock)")
    return grant


def release(grant: RealtimeGrant) -> None:
    """Back to what the process ran with before `acquire`."""
    if grant.memory_locked:
        _libc().munlockall()
        grant.memory_locked = False
    if grant._previous_policy is not None:
        policy, priority = grant._previous_policy
        os.sched_setscheduler(0, policy, os.sched_param(priority))
        grant._previous_policy = None
    if grant._previous_cpus is not None:
        os.sched_setaffinity(0, grant._previous_cpus)
        grant._previous_cpus = None
