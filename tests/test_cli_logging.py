"""-v / -q on the commands: hiwalk's log lines as they always printed, results on stdout, problems on stderr."""

from __future__ import annotations

import logging

import pytest

from hiwalk.cli_args import OneLineParser, add_verbosity, configure_logging
from hiwalk.deploy.plot import main as plot_main
from hiwalk.mock.cli import main as mock_main


@pytest.mark.parametrize(("flags", "shown"), [([], {"info", "warning"}), (["-v"], {"debug", "info", "warning"}),
                                              (["-q"], {"warning"})])
def test_the_level_follows_the_flags_and_warnings_always_reach_stderr(flags, shown, capsys) -> None:
    parser = OneLineParser(prog="x")
    add_verbosity(parser)
    configure_logging(parser.parse_args(flags).log_level)
    log = logging.getLogger("hiwalk.some.module")
    log.debug("debug")
    log.info("info")
    log.warning("warning")
    out, err = capsys.readouterr()
    assert set(out.split()) == shown - {"warning"}
    assert err.split() == ["warning"]


def test_verbose_and_quiet_together_are_a_usage_error(capsys) -> None:
    with pytest.raises(SystemExit) as stop:
        plot_main(["-v", "-q", "somewhere"])
    assert stop.value.code == 2
    assert "not allowed with argument" in capsys.readouterr().err


@pytest.mark.parametrize("quiet", [[], ["-q"]])
def test_an_error_is_one_line_on_stderr_quiet_or_not(quiet, tmp_path, capsys) -> None:
    assert plot_main([*quiet, str(tmp_path / "no-such-run")]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err.startswith("hiwalk-plot: ") and err.count("\n") == 1


def test_the_mock_reports_a_bad_robot_directory_on_stderr(tmp_path, capsys) -> None:
    assert mock_main(["--can", "vcan0", "--robot", str(tmp_path), "-q"]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.startswith("hiwalk-mock: ") and err.count("\n") == 1


def test_a_library_call_prints_to_the_streams_of_the_moment(capsys) -> None:
    """No command configured anything: the package logger still prints, to whatever stdout and stderr are now."""
    logging.getLogger("hiwalk.train.runner").info("progress")
    logging.getLogger("hiwalk.deploy.session").error("refused")
    assert capsys.readouterr() == ("progress\n", "refused\n")
