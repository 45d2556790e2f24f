"""hiwalk-sysid on the mock: a short lockstep excitation with a hidden motor model is fitted back (a few terms, the
deterministic), the rollout holds and delays targets as the motors do, and bad runs are refused in one line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from hiwalk.deploy.excitation import ExcitationConfig
from hiwalk.deploy.loop import LoopConfig
from hiwalk.deploy.session import SessionOptions
from hiwalk.mock.actuators import ActuatorModel
from hiwalk.robot import load_robot
from hiwalk.sysid.cli import main as sysid_main
from hiwalk.sysid.rollouts import held_targets
from hiwalk.sysid.runs import RunError, read_segment
from hiwalk.sysid.wire import wire_gains
from tests.sysid.sessions import recorded_run

ROBOT = load_robot()
HIDDEN = {"5047_36": {"armature": 0.018, "frictionloss": 0.15},
          "4438_32": {"armature": 0.007, "frictionloss": 0.08},
          "4538": {"armature": 0.014, "frictionloss": 0.12}}


def _excitation_run(tmp: Path, name: str, actuators: Path | None, seconds: float, **changes) -> Path:
    options = SessionOptions(mock=True, lockstep=True, mock_initial="hanging", mock_actuators=actuators,
                             can=",".join(f"sysid-test-{name}-{p}" for p in ROBOT.can.ports), runs=tmp / name,
                             passive_time=0.02, stand_time=1.0, rest_time=0.0,
                             excite=ExcitationConfig(duration_s=seconds, fade_s=0.3),
                             loop=LoopConfig(ramp_min_s=0.6, damp_hold_s=0.06))
    return recorded_run(options.__class__(**{**options.__dict__, **changes}))


@pytest.fixture(scope="module")
def hidden_run(tmp_path_factory) -> tuple[Path, Path]:
    tmp = tmp_path_factory.mktemp("sysid")
    actuators = tmp / "hidden.yaml"
    actuators.write_text(yaml.safe_dump({"motors": HIDDEN}))
    return _excitation_run(tmp, "hidden", actuators, 2.5), tmp


def test_a_short_excitation_gives_back_the_hidden_armature_and_friction(hidden_run, capsys):
    run, tmp = hidden_run
    out = tmp / "fit"
    assert sysid_main([str(run), "--out", str(out), "--terms", "armature,frictionloss,delay", "--warm-start", "10",
                       "--iterations", "12"]) == 0
    identified = yaml.safe_load((out / "identified.yaml").read_text())
    for model, truth in HIDDEN.items():
        for term, value in truth.items():
            assert identified["motors"][model][term] == pytest.approx(value, rel=0.15), (model, term)
    rms = identified["identification"]["position_rms_rad"]
    assert rms["before"] > 3 * rms["after"]
    assert identified["identification"]["description_hash"] == ROBOT.description_hash
    assert (out / "report.png").stat().st_size > 10_000
    # the identified file is an actuator file: the mock runs on it
    model = ActuatorModel.from_file(out / "identified.yaml", ROBOT)
    knee = ROBOT.joint_names.index("l_knee")
    assert model["armature"][knee] == pytest.approx(HIDDEN["5047_36"]["armature"], rel=0.15)


def test_held_targets_act_after_their_delay_and_blend_a_part_step():
    times = np.array([0.0, 0.02, 0.04])
    targets = np.array([[0.0], [1.0], [1.0]])
    whole = held_targets(times, targets, np.array([0.003]), 0.0, 0.001, 40)
    np.testing.assert_allclose(whole[:, 0], np.r_[np.zeros(23), np.ones(18)], atol=1e-9)
    part = held_targets(times, targets, np.array([0.0035]), 0.0, 0.001, 40)
    np.testing.assert_allclose(part[22:25, 0], [0.0, 0.5, 1.0], atol=1e-9)


def test_the_simulated_gains_are_the_ones_the_wire_carries():
    kp, kd = wire_gains(ROBOT)
    wrist = ROBOT.joint_names.index("l_wrist_yaw")
    assert kd[wrist] == pytest.approx(0.0955, abs=5e-4)  # 0.1 Nm s/rad does not survive the 12-bit field
    np.testing.assert_allclose(kp, ROBOT.array("kp"), rtol=0.01)


def test_a_run_that_is_not_an_excitation_is_refused_in_one_line(hidden_run, tmp_path, caplog):
    run, _ = hidden_run
    meta = json.loads((run / "meta.json").read_text())
    copy = tmp_path / "walk"
    copy.mkdir()
    for item in run.iterdir():
        if item.is_file():
            (copy / item.name).write_bytes(item.read_bytes())
    (copy / "cycles").symlink_to(run / "cycles")
    meta["excitation"] = None
    (copy / "meta.json").write_text(json.dumps(meta))
    with pytest.raises(RunError, match="not an excitation run"):
        read_segment(copy, ROBOT)
    assert sysid_main([str(copy)]) == 2
    assert sysid_main([str(tmp_path / "nothing")]) == 2
    lines = [r.getMessage() for r in caplog.records if r.levelname == "ERROR"]
    assert len(lines) == 2 and all("\n" not in line and line.startswith("hiwalk-sysid: ") for line in lines)


def test_excitation_and_walking_runs_together_are_refused_in_one_line(hidden_run, tmp_path, caplog):
    run, _ = hidden_run
    walk = tmp_path / "walk"
    walk.mkdir()
    for item in run.iterdir():
        if item.is_file():
            (walk / item.name).write_bytes(item.read_bytes())
    meta = json.loads((run / "meta.json").read_text())
    meta["excitation"] = None
    (walk / "meta.json").write_text(json.dumps(meta))
    assert sysid_main([str(run), str(walk), "--out", str(tmp_path / "fit")]) == 2
    lines = [r.getMessage() for r in caplog.records if r.levelname == "ERROR"]
    assert len(lines) == 1 and "a walking run among excitation runs" in lines[0] and str(walk) in lines[0]
    assert not (tmp_path / "fit" / "identified.yaml").exists()
