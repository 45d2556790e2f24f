"""Where a control cycle's time goes: a stopwatch of its named moments, and the summaries of many cycles.

One cycle marks its moments on a `CycleStopwatch` (`CYCLE_MARKS`, in their order); the spans between them
(`SPANS`) are the row's timing columns (cycle_record.py) and the figures `CycleTimes.summary()` gives the benchmark.
"""

from __future__ import annotations

import math
import time
from dataclasses import make_dataclass

import numpy as np

# A cycle's moments in order: the tick taken, the state request sent, the wait for the replies over, the policy
# warmed (skipped when not), the replies received, the command ready, sent, its row recorded, the telemetry
# flushed.
CYCLE_MARKS = ("ticked", "requested", "waited", "warmed", "received", "decided", "sent", "recorded", "flushed")
# The spans a row and the summary record, by name: (from, to) among CYCLE_MARKS.
SPANS = {
    "request": ("ticked", "requested"),
    "warm": ("waited", "warmed"),
    "receive": ("warmed", "received"),
    "work": ("received", "decided"),  # replies in -> command ready: the controller's part before the send
    "send": ("decided", "sent"),
    "response": ("received", "sent"),  # replies in -> command on the bus: the controller's share of the latency
    "recording": ("sent", "recorded"),
    "flush": ("recorded", "flushed"),
}


# One cycle's spans as attributes (s): the fields are SPANS' names.
Spans = make_dataclass("Spans", [(name, float) for name in SPANS], slots=True, frozen=False)


class CycleStopwatch:
    """The moments of the cycle under way by name (time.perf_counter s); `spans()` gives the times between them,
    nan for a span whose ending step was skipped this cycle."""

    __slots__ = ("_at", "_skipped")

    def __init__(self) -> None:
        self._at = dict.fromkeys(CYCLE_MARKS, math.nan)
        self._skipped: set[str] = set()

    def mark(self, moment: str) -> None:
        self._at[moment] = time.perf_counter()
        if self._skipped:
            self._skipped.discard(moment)

    def skip(self, moment: str) -> None:
        """The step ending at `moment` did not run: the moment is the one before it."""
        self._at[moment] = self._at[CYCLE_MARKS[CYCLE_MARKS.index(moment) - 1]]
        self._skipped.add(moment)

    def spans(self) -> Spans:
        """Every span SPANS names (s), at once; those of moments not yet marked this cycle are the last cycle's."""
        at, skipped = self._at, self._skipped
        return Spans(*[math.nan if end in skipped else at[end] - at[start] for start, end in SPANS.values()])


class DurationStats:
    """Count, maximum and percentiles of durations (s) in a fixed amount of memory, however long a session runs.

    A log-binned histogram (HdrHistogram's idea): 240 bins a decade from 0.1 us to 100 s, so a percentile is
    within 1 % of the exact one. Durations under 0.1 us count as 0; over 100 s, as the maximum. `samples`
    keeps every value too, for a benchmark that needs them cycle by cycle (memory then grows with the session).
    """

    LOW_S, HIGH_S, BINS_PER_DECADE = 1e-7, 100.0, 240

    def __init__(self, keep_samples: bool = False) -> None:
        decades = math.log10(self.HIGH_S / self.LOW_S)
        self._bins = round(decades * self.BINS_PER_DECADE)
        self._counts = np.zeros(self._bins + 2, dtype=np.int64)  # [under LOW_S, bins..., over HIGH_S]
        self.count = 0
        self.max = -math.inf
        self.samples: list[float] | None = [] if keep_samples else None

    def add(self, seconds: float) -> None:
        if seconds < self.LOW_S:
            index = 0
        else:
            index = min(int(math.log10(seconds / self.LOW_S) * self.BINS_PER_DECADE) + 1, self._bins + 1)
        self._counts[index] += 1
        self.count += 1
        self.max = max(self.max, seconds)
        if self.samples is not None:
            self.samples.append(seconds)

    def quantile(self, q: float) -> float:
        """The q-quantile (0..1) of the durations added: the geometric middle of its bin, at most the maximum."""
        if self.count == 0:
            return math.nan
        index = int(np.searchsorted(np.cumsum(self._counts), max(1, math.ceil(q * self.count))))
        if index == 0:
            return 0.0
        if index > self._bins:
            return self.max
        middle = self.LOW_S * 10.0 ** ((index - 0.5) / self.BINS_PER_DECADE)
        return min(middle, self.max)


_TIMED = ("work", "response", "request", "send", "receive", "flush", "lateness", "warm", "inference")


class CycleTimes:
    """Per-cycle timings (s), summarised as they come: own work (recording the row included), response
    (replies in -> command on the bus), request, send, receive, flush (telemetry written after the command is
    out), lateness; warm-up and inference on walking cycles only."""

    def __init__(self, keep_samples: bool = False) -> None:
        self.work, self.response, self.request, self.send, self.receive, self.flush, self.lateness, self.warm, \
            self.inference = (DurationStats(keep_samples) for _ in _TIMED)
        self.missed = 0

    def add_cycle(self, watch: CycleStopwatch, lateness: float, missed: bool, inference: float | None) -> None:
        """One cycle's figures; the summary's work includes recording the row (the row's own work does not)."""
        spans = watch.spans()
        self.work.add(spans.work + spans.recording)
        self.response.add(spans.response)
        self.request.add(spans.request)
        self.send.add(spans.send)
        self.receive.add(spans.receive)
        self.flush.add(spans.flush)
        if not math.isnan(spans.warm):
            self.warm.add(spans.warm)
        self.lateness.add(lateness)
        self.missed += missed
        if inference is not None:
            self.inference.add(inference)

    def summary(self) -> dict[str, float]:
        def stats(name: str, values: DurationStats) -> dict[str, float]:
            if not values.count:
                return {}
            return {f"{name}_p50_ms": values.quantile(0.5) * 1e3, f"{name}_p99_ms": values.quantile(0.99) * 1e3,
                    f"{name}_max_ms": values.max * 1e3}

        names = {"lateness": "jitter"}
        return {"cycles": self.work.count, "deadline_misses": self.missed,
                **{k: v for name in _TIMED for k, v in stats(names.get(name, name), getattr(self, name)).items()}}
