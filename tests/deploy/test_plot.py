"""hiwalk-plot refuses what is not a run folder and plots one from before the state request (the plots of a
real run: test_session's full session)."""

from __future__ import annotations

import numpy as np

from hiwalk.deploy.loop import LoopConfig
from hiwalk.deploy.plot import main
from hiwalk.deploy.run_plots import plot_run
from hiwalk.deploy.telemetry import CYCLES_DIR, read_cycles


def test_a_folder_that_is_not_a_run_is_refused_in_one_line(tmp_path, capsys):
    assert main([str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"hiwalk-plot: {tmp_path}: not a deploy run folder (no meta.json)"


def test_a_run_folder_from_before_the_state_request_still_plots(open_session):
    with open_session(loop=LoopConfig(ramp_min_s=0.2, damp_hold_s=0.04, duration_s=0.3)) as session:
        session.run()
        folder = session.folder
    for chunk in (folder / CYCLES_DIR).glob("*.npz"):
        fields = dict(np.load(chunk))
        del fields["request"]
        np.savez(chunk, **fields)
    assert "request" not in read_cycles(folder)
    assert (folder / "plots" / "timing.png") in plot_run(folder)
