"""benchmarks/fault_campaign.py: a fault starts where the campaign says, its session ends in the trip the
safety layer owes it, and the row reports it; bad options are one line."""

import importlib.util
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "fault_campaign.py"
_spec = importlib.util.spec_from_file_location("fault_campaign", SCRIPT)
campaign = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = campaign
_spec.loader.exec_module(campaign)


def test_a_stall_near_the_timeout_ends_in_overrun_before_the_motors_brake(tmp_path, capsys):
    assert campaign.main(["--quick", "--seconds", "0.5", "--only", "stall 70", "--runs", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    row = next(line for line in out.splitlines() if line.startswith("| loop stall 70 ms"))
    cells = [cell.strip() for cell in row.strip("|").split("|")]
    assert cells[1:4] == ["1", "1 (overrun 1)", "1/1"]  # sessions, trips, DAMP before the motors' timeout
    assert cells[5] == "0" and cells[8] == "1/1"  # no fall before DAMP; the run folder reads back


def test_every_fault_of_the_issue_is_in_the_matrix():
    names = " | ".join(s.name for s in campaign.scenarios())
    for word in ("replies 1%", "commands 5%", "both ways 20%", "delay 5 ms", "delay 15 ms", "delay 25 ms",
                 "silent motor", "silent port", "fault code", "heat", "IMU dropout", "IMU frozen", "glitched",
                 "nan", "inf", "huge", "oscillating", "stall"):
        assert word in names


@pytest.mark.parametrize("argv", [["--sessions", "0"], ["--seconds", "nan"], ["--only", "no such fault"]])
def test_bad_options_are_one_line(argv, capsys):
    with pytest.raises(SystemExit) as exit_info:
        campaign.main(argv)
    assert exit_info.value.code == 2
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert "error:" in last and argv[0] in last
