"""Excitation (`hiwalk-deploy --excite`): inside each joint's room and speed, at rest at both ends, separate
frequencies per joint, and a hung lockstep session that records it through the safety layer."""

from __future__ import annotations

import numpy as np
import pytest

from hiwalk.deploy.excitation import Excitation, ExcitationConfig, joint_groups, joint_room
from hiwalk.deploy.session import Session, run_to_end
from hiwalk.deploy.telemetry import read_run
from hiwalk.robot import load_robot

from .conftest import quick_options

ROBOT = load_robot()


@pytest.mark.parametrize("signal", ["multisine", "chirp"])
def test_the_signal_stays_inside_each_joints_room_and_speed_and_rests_at_both_ends(signal):
    config = ExcitationConfig(signal=signal, duration_s=12.0, amplitude_rad=0.3, max_speed_rad_s=1.5)
    excitation = Excitation(ROBOT, config)
    t = np.arange(0.0, config.duration_s, 0.002)
    offsets = np.stack([excitation.offsets(x) for x in t])
    room = joint_room(ROBOT)
    assert (np.abs(offsets).max(axis=0) <= np.minimum(0.3, 0.8 * room) + 1e-9).all()
    assert np.abs(np.diff(offsets, axis=0)).max() / 0.002 <= 1.5 * 1.05
    assert np.abs(offsets[0]).max() < 1e-6 and np.abs(excitation.offsets(config.duration_s)).max() < 1e-6
    moving = np.ptp(offsets, axis=0) > 0
    assert moving[room > 0.01].all()  # every joint with room to move moves


def test_multisine_joints_have_frequencies_of_their_own():
    excitation = Excitation(ROBOT, ExcitationConfig(duration_s=20.0))
    seen = np.concatenate(excitation._frequencies)
    assert len(np.unique(seen)) == len(seen) and all(len(f) >= 4 for f in excitation._frequencies)


def test_joint_groups_cover_every_joint_once():
    groups = joint_groups(ROBOT)
    assert sorted(i for g in groups.values() for i in g) == list(range(len(ROBOT.joints)))
    assert {"l_leg", "r_leg", "l_arm", "r_arm", "waist"} == set(groups)


def test_a_bad_excitation_config_is_refused():
    with pytest.raises(ValueError, match="low_hz 5 must be below high_hz 4"):
        ExcitationConfig(low_hz=5.0)


def test_a_hung_excitation_session_records_the_excited_targets_and_comes_to_rest(policy_path, tmp_path):
    config = ExcitationConfig(duration_s=3.0, fade_s=0.5)
    session = Session(quick_options(policy_path, tmp_path / "runs", mock_initial="hanging", excite=config))
    code = run_to_end(session)
    assert code == "finished"
    meta, cycles, _ = read_run(session.folder)
    walking = cycles["state"] == meta["states"].index("walk")
    assert 2.9 <= walking.sum() / ROBOT.policy_rate_hz <= 3.1
    target = cycles["target"][walking]
    np.testing.assert_allclose(cycles["action"][walking] + ROBOT.array("default_position"), target, atol=1e-5)
    assert (np.ptp(target, axis=0) > 0.05).sum() >= 20  # the joints moved
    tracking = np.abs(cycles["position"][walking] - target).max()
    assert tracking < 0.2 and meta["excitation"]["signal"] == "multisine"
    assert cycles["state"][-1] == meta["states"].index("damp")
