"""The learner's thread count: every core while it has them, half once other processes slow it down for good."""

import pytest

from hiwalk.train import threads as T
from hiwalk.train.null_env import null_env_for
from hiwalk.train.runner import train
from tests.train.test_training_smoke import ROBOT, tiny


def governor(**kwargs) -> tuple[T.LearnerThreads, list[int]]:
    calls: list[int] = []
    return T.LearnerThreads(2, 1, set_threads=calls.append, **kwargs), calls


def test_a_lasting_slowdown_steps_down_to_half_the_cores_once():
    threads, calls = governor(settle=2, reference_iterations=3, slowdown=2.0, patience=3)
    for seconds in (9.0, 6.0, 2.0, 2.2, 1.8):  # the first two settle (compilation, warm caches)
        assert threads.observe(seconds) is None
    assert threads.reference == 2.0
    assert [threads.observe(s) for s in (4.5, 5.0)] == [None, None]
    message = threads.observe(20.0)
    assert message is not None and "20.00 s" in message and "2.00 s" in message and "2 -> 1" in message
    assert calls == [2, 1] and threads.threads == 1
    assert [threads.observe(s) for s in (20.0, 1.0, 20.0, 20.0, 20.0)] == [None] * 5  # for good
    assert calls == [2, 1]


def test_a_passing_slowdown_or_a_slow_start_keeps_every_core():
    threads, calls = governor(settle=1, reference_iterations=2, patience=3)
    for seconds in (30.0, 2.0, 2.0, 5.0, 5.0, 3.9, 5.0, 5.0, 2.0, 4.1):
        assert threads.observe(seconds) is None
    assert calls == [2] and threads.threads == 2


def test_a_fixed_count_is_set_and_left_alone(monkeypatch):
    set_to: list[int] = []
    monkeypatch.setattr(T.torch, "set_num_threads", set_to.append)
    monkeypatch.setattr(T.os, "sched_getaffinity", lambda pid: {0, 1, 2, 3})
    assert T.learner_threads(3) is None and set_to == [3]


@pytest.mark.parametrize(("load", "start"), [(0.3, 4), (0.9, 2)])
def test_the_default_starts_at_every_core_unless_the_machine_is_busy(monkeypatch, load, start):
    set_to: list[int] = []
    monkeypatch.setattr(T.torch, "set_num_threads", set_to.append)
    monkeypatch.setattr(T.os, "sched_getaffinity", lambda pid: {0, 1, 2, 3})
    monkeypatch.setattr(T, "busy_cores", lambda: load)
    governed = T.learner_threads(0)
    assert governed is not None and governed.threads == start and governed.shared == 2 and set_to == [start]


def test_training_reports_every_iteration_to_the_governor(tmp_path):
    seen: list[float] = []

    class Recorder(T.LearnerThreads):
        def observe(self, learn_seconds: float) -> str | None:
            seen.append(learn_seconds)
            return None

    train(tiny("lean", "mlp"), ROBOT, tmp_path / "run", null_env_for,
          threads=Recorder(1, 1, set_threads=lambda n: None))
    assert len(seen) == 2 and all(s > 0 for s in seen)


def test_busy_cores_counts_what_is_not_idle_across_the_machine(tmp_path, monkeypatch):
    stat = tmp_path / "stat"
    #            user nice system idle iowait irq softirq steal
    before = "cpu  100 0 50 800 50 0 0 0\ncpu0 50 0 25 400 25 0 0 0\ncpu1 50 0 25 400 25 0 0 0\nintr 1\n"
    after = "cpu  250 0 100 850 50 0 0 0\ncpu0 1 0 0 0 0 0 0 0\ncpu1 1 0 0 0 0 0 0 0\nintr 2\n"
    stat.write_text(before)
    monkeypatch.setattr(T.time, "sleep", lambda seconds: stat.write_text(after))
    # 200 of 250 ticks busy on a 2-cpu machine: 1.6 cores' worth
    assert T.busy_cores(stat=stat) == pytest.approx(1.6)
    monkeypatch.setattr(T.os, "getloadavg", lambda: (0.25, 0.0, 0.0))
    assert T.busy_cores(stat=tmp_path / "absent") == 0.25
