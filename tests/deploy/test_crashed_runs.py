"""A run a crash cut short stays readable: its cut last record is reported and skipped, the rest read; the
readers say first when a run has no ending or never walked."""

from __future__ import annotations

import json
import logging
import shutil
from pathlib import Path

import numpy as np
import pytest

from hiwalk.deploy import plot
from hiwalk.deploy.cli import run_session
from hiwalk.deploy.loop import LoopConfig
from hiwalk.deploy.session import EXIT_CODES
from hiwalk.deploy.telemetry import CYCLES_DIR, EVENTS_FILE, META_FILE, read_cycles, read_events, read_run, run_notes
from hiwalk.eval import cli as eval_cli
from hiwalk.shipped import DEFAULT_POLICY

from .conftest import quick_options


@pytest.fixture(scope="module")
def walked(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A run that walked 1.5 s (several cycle chunks), came to rest and ended."""
    runs = tmp_path_factory.mktemp("walked")
    options = quick_options(DEFAULT_POLICY, runs, command="0.3,0,0",
                            loop=LoopConfig(ramp_min_s=0.6, damp_hold_s=0.06, duration_s=2.4))
    assert run_session(options) == EXIT_CODES["finished"]
    return next(runs.iterdir())


def _copy(walked: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(walked, tmp_path / "run"))


def test_a_cut_last_event_is_reported_and_skipped(walked, tmp_path, caplog):
    run = _copy(walked, tmp_path)
    whole = read_events(run)
    (run / EVENTS_FILE).write_text((run / EVENTS_FILE).read_text() + '{"t": 9.5, "wall": 1.0, "ki')
    with caplog.at_level(logging.WARNING):
        assert read_events(run) == whole
    [record] = caplog.records
    assert f"line {len(whole) + 1}: cut short" in record.getMessage() and EVENTS_FILE in record.getMessage()


def test_a_cut_last_cycle_chunk_is_reported_and_skipped(walked, tmp_path, caplog):
    run = _copy(walked, tmp_path)
    chunks = sorted((run / CYCLES_DIR).glob("[0-9]*.npz"))
    assert len(chunks) >= 3
    before_last = sum(len(np.load(c)["time"]) for c in chunks[:-1])
    data = chunks[-1].read_bytes()
    chunks[-1].write_bytes(data[: len(data) // 2])
    with caplog.at_level(logging.WARNING):
        cycles = read_cycles(run)
    assert len(cycles["time"]) == before_last
    assert chunks[-1].name in caplog.records[0].getMessage()


def _crashed(walked: Path, folder: Path) -> Path:
    """What a SIGKILL leaves: no ending in meta.json, the last event cut."""
    run = Path(shutil.copytree(walked, folder))
    meta = json.loads((run / META_FILE).read_text())
    for key in ("ended", "exit", "exit_code", "message"):
        meta.pop(key)
    (run / META_FILE).write_text(json.dumps(meta))
    (run / EVENTS_FILE).write_text((run / EVENTS_FILE).read_text() + '{"t": 3')
    return run


@pytest.mark.parametrize("reader", ["plot", "eval"])
def test_plot_and_eval_say_first_that_a_run_has_no_ending(walked, tmp_path, capsys, reader):
    run = _crashed(walked, tmp_path / "run")
    capsys.readouterr()
    if reader == "plot":
        assert plot.main([str(run)]) == 0
    else:
        assert eval_cli.main(["--run", str(run), "--output", str(tmp_path / "eval")]) == 0
    first = capsys.readouterr().err.splitlines()
    assert "cut short" in first[0] and "has no ending" in first[1], first[:2]


def test_eval_says_first_that_a_run_never_walked(tmp_path, capsys):
    options = quick_options(DEFAULT_POLICY, tmp_path / "runs", stand_time=None,
                            loop=LoopConfig(ramp_min_s=0.6, damp_hold_s=0.06, duration_s=1.5))
    assert run_session(options) == EXIT_CODES["finished"]
    run = next((tmp_path / "runs").iterdir())
    meta, cycles, _ = read_run(run)
    assert run_notes(meta, cycles) == [f"the run never walked (no cycle in WALK: {meta['message']})"]
    capsys.readouterr()
    eval_cli.main(["--run", str(run), "--output", str(tmp_path / "eval")])
    err = capsys.readouterr().err.splitlines()
    assert err and "never walked" in err[0]


def test_a_whole_run_that_walked_has_no_notes(walked):
    meta, cycles, _ = read_run(walked)
    assert run_notes(meta, cycles) == []
