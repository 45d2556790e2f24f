"""Which request a motor's state reply answers, and whether it answers it fresh: the protocol has no sequence
numbers, so a reply is matched by its layout and its arrival time on the bus clock (docs/hal.md)."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from hiwalk.hal.protocol import Query

_REQUEST_HISTORY = 8  # requests a reply can be matched to: 4 cycles back, far beyond any fresh reply
_TIME_EPS = 1e-9


@dataclass(frozen=True)
class Request:
    seq: int
    query: Query  # the reply layout it asks for
    sent_at: float  # bus clock
    window_s: float  # a reply later than this after sent_at is late
    command: bool


class ReplyCounts(Protocol):
    late: int  # replies after their request's window or the next request, or to an older request
    duplicates: int  # second answers to one request (a replay)


class ReplyMatcher:
    """The last requests sent and, per motor, the last one it answered."""

    def __init__(self, motors: int) -> None:
        self._requests: deque[Request] = deque(maxlen=_REQUEST_HISTORY)
        self._answered = np.full(motors, -1)  # seq of the last request each motor answered
        self._seq = 0
        self.latest: Request | None = None  # the last request sent

    def begin(self, query: Query, now: float, window_s: float, command: bool) -> None:
        self._seq += 1
        self.latest = Request(self._seq, query, now, window_s, command)
        self._requests.append(self.latest)

    def fresh(self, motor: int, query: Query, arrival: float, counts: ReplyCounts) -> Request | None:
        """The request motor `motor`'s reply of layout `query`, arrived at `arrival`, answers fresh: its first
        answer to it, within its window and before the next request; None (counted late or a duplicate) else."""
        request, after = self._match(query, arrival)
        if request is None or request.seq < self._answered[motor]:
            counts.late += 1  # older than any request kept, or out of order: not this cycle's state
            return None
        if request.seq == self._answered[motor]:
            counts.duplicates += 1
            return None
        self._answered[motor] = request.seq
        if (arrival - request.sent_at > request.window_s + _TIME_EPS
                or (after is not None and arrival >= after.sent_at - _TIME_EPS)):
            counts.late += 1
            return None
        return request

    def _match(self, query: Query, arrival: float) -> tuple[Request | None, Request | None]:
        """The latest request of this layout sent before `arrival`, and the request after it (None: none)."""
        after = None
        for request in reversed(self._requests):
            if request.query is query and request.sent_at <= arrival + _TIME_EPS:
                return request, after
            after = request
        return None, None
