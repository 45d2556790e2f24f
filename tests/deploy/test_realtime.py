"""Real-time settings: granted where the kernel allows, one line saying what runs where it does not, and given
back after the session."""

from __future__ import annotations

import ctypes
import errno
import os

import pytest

from hiwalk.deploy import realtime
from hiwalk.deploy.realtime import RealtimeRequest, acquire, release


def _refuse(*_: object) -> None:
    raise PermissionError(errno.EPERM, "Operation not permitted")


class _Libc:
    def __init__(self, result: int) -> None:
        self.result, self.calls = result, []

    def mlockall(self, flags: int) -> int:
        self.calls.append(("mlockall", flags))
        if self.result:
            ctypes.set_errno(errno.ENOMEM)  # what RLIMIT_MEMLOCK gives
        return self.result

    def munlockall(self) -> int:
        self.calls.append(("munlockall",))
        return 0


def test_a_refused_scheduler_and_memory_lock_are_one_line_and_the_session_runs_on(monkeypatch):
    monkeypatch.setattr(os, "sched_setscheduler", _refuse)
    monkeypatch.setattr(realtime, "_libc", lambda: _Libc(-1))
    before = os.sched_getscheduler(0)
    grant = acquire(RealtimeRequest(priority=40))
    assert grant.scheduler == "SCHED_OTHER" and not grant.memory_locked
    assert grant.line() == ("real time: SCHED_OTHER, memory not locked, on any cpu (refused: SCHED_FIFO 40: "
                            "Operation not permitted (limits.conf rtprio, or CAP_SYS_NICE); mlockall: "
                            "Cannot allocate memory (limits.conf memlock))")
    assert os.sched_getscheduler(0) == before
    release(grant)


def test_fifo_memory_lock_and_a_core_are_granted_then_given_back(monkeypatch):
    libc = _Libc(0)
    monkeypatch.setattr(realtime, "_libc", lambda: libc)
    cpus, policy = os.sched_getaffinity(0), os.sched_getscheduler(0)
    cpu = min(cpus)
    grant = acquire(RealtimeRequest(priority=5, cpu=cpu))
    try:
        if grant.refused and grant.scheduler != "SCHED_FIFO":  # not root and no rtprio here: what it said
            assert "SCHED_FIFO 5" in grant.line()
            pytest.skip(f"this machine refuses SCHED_FIFO: {grant.line()}")
        assert os.sched_getscheduler(0) == os.SCHED_FIFO and os.sched_getparam(0).sched_priority == 5
        assert os.sched_getaffinity(0) == {cpu} and grant.memory_locked
        assert grant.record() == {"scheduler": "SCHED_FIFO", "priority": 5, "memory_locked": True, "cpus": [cpu],
                                  "refused": []}
        assert grant.line() == f"real time: SCHED_FIFO priority 5, memory locked, on cpu {cpu}"
    finally:
        release(grant)
    assert os.sched_getscheduler(0) == policy and os.sched_getaffinity(0) == cpus
    assert libc.calls == [("mlockall", realtime.MCL_CURRENT | realtime.MCL_FUTURE), ("munlockall",)]


def test_priority_zero_asks_for_nothing(monkeypatch):
    monkeypatch.setattr(os, "sched_setscheduler", lambda *a: pytest.fail("asked for a scheduler"))
    monkeypatch.setattr(realtime, "_libc", lambda: pytest.fail("asked to lock memory"))
    grant = acquire(RealtimeRequest(priority=0))
    assert grant.line() == "real time: SCHED_OTHER, memory not locked, on any cpu"
