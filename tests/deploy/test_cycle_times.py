"""The loop's timing summary: percentiles within 1 % of numpy's, in memory that does not grow with the session."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hiwalk.deploy.cycle_times import CycleTimes, DurationStats


@pytest.mark.parametrize("q", [0.5, 0.9, 0.99])
def test_a_percentile_is_within_one_percent_of_the_exact_one(q: float) -> None:
    durations = np.random.default_rng(0).lognormal(mean=math.log(6e-4), sigma=0.6, size=20_000)
    stats = DurationStats()
    for value in durations:
        stats.add(float(value))
    exact = np.quantile(durations, q, method="inverted_cdf")
    assert stats.quantile(q) == pytest.approx(exact, rel=0.01)
    assert stats.max == durations.max()
    assert stats.count == len(durations)


def test_memory_does_not_grow_with_the_number_of_cycles() -> None:
    stats = DurationStats()
    stats.add(1e-3)
    size = stats._counts.nbytes
    for value in np.random.default_rng(1).uniform(1e-5, 0.05, size=100_000):
        stats.add(float(value))
    assert stats._counts.nbytes == size
    assert stats.samples is None


def test_durations_outside_the_bins_are_counted_and_bounded_by_the_maximum() -> None:
    stats = DurationStats()
    for value in (0.0, -1e-6, 1e-9):
        stats.add(value)
    assert stats.quantile(0.5) == 0.0
    stats.add(500.0)
    assert stats.quantile(1.0) == 500.0 and stats.max == 500.0


def test_an_empty_summary_names_no_percentiles_and_a_full_one_every_timing() -> None:
    times = CycleTimes()
    assert times.summary() == {"cycles": 0, "deadline_misses": 0}
    for name in ("work", "response", "request", "send", "receive", "flush", "lateness", "warm", "inference"):
        getattr(times, name).add(2e-3)
    summary = times.summary()
    assert summary["cycles"] == 1
    assert summary["jitter_p50_ms"] == pytest.approx(2.0, rel=0.01)
    assert summary["inference_max_ms"] == 2.0
    assert len(summary) == 2 + 9 * 3


def test_keeping_samples_keeps_every_value_in_order() -> None:
    stats = DurationStats(keep_samples=True)
    for value in (3e-3, 1e-3, 2e-3):
        stats.add(value)
    assert stats.samples == [3e-3, 1e-3, 2e-3]
