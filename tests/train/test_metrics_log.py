"""metrics.csv as written by RunLogWriter and read back by the benchmarks."""

from __future__ import annotations

import pytest

from hiwalk.train.config import ConfigError
from hiwalk.train.runner import RunLogWriter, parse_metrics, read_metrics, training_seconds


def test_what_the_writer_logs_reads_back_by_tag_and_iteration(tmp_path):
    writer = RunLogWriter(str(tmp_path), tensorboard=False)
    for it in range(3):
        writer.add_scalar("Perf/collection_time", 1.0 + it, it)
        writer.add_scalar("Perf/learning_time", 0.5, it)
        writer.add_scalar("Train/mean_reward", 10.0 * it, it)
    writer.stop()
    metrics = read_metrics(tmp_path)
    assert metrics["Train/mean_reward"] == {0: 0.0, 1: 10.0, 2: 20.0}
    assert training_seconds(metrics) == pytest.approx({0: 1.5, 1: 4.0, 2: 7.5})


def test_a_re_logged_iteration_keeps_the_later_value():
    text = "iteration,tag,value\n0,Train/mean_reward,1\n1,Train/mean_reward,2\n1,Train/mean_reward,5\n"
    assert parse_metrics(text)["Train/mean_reward"] == {0: 1.0, 1: 5.0}


def test_training_seconds_count_a_re_logged_iteration_once():
    # iteration 1 was logged, the run killed before its checkpoint, then resumed at 1 again
    rows = ["0,Perf/collection_time,2", "0,Perf/learning_time,1", "1,Perf/collection_time,9",
            "1,Perf/learning_time,9", "1,Perf/collection_time,2", "1,Perf/learning_time,1"]
    metrics = parse_metrics("iteration,tag,value\n" + "\n".join(rows) + "\n")
    assert training_seconds(metrics) == {0: 3.0, 1: 6.0}


def test_a_folder_without_metrics_is_named_in_the_error(tmp_path):
    with pytest.raises(ConfigError, match=r"metrics.csv: no such file \(expected a hiwalk-train run folder\)"):
        read_metrics(tmp_path)
