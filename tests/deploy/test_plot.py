"""hiwalk-plot refuses what is not a run folder (the plots of a real run: test_session's full session)."""

from __future__ import annotations

from hiwalk.deploy.plot import main


def test_a_folder_that_is_not_a_run_is_refused_in_one_line(tmp_path, capsys):
    assert main([str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"hiwalk-plot: {tmp_path}: not a deploy run folder (no meta.json)"
