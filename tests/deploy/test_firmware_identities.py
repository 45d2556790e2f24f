"""Hardware in the loop once per firmware identity the probe accepts (lockstep, short): the whole deploy walks;
and once per identity it refuses: hiwalk-deploy ends with exit code "hardware" before any motor is enabled."""

from __future__ import annotations

import pytest

from hiwalk.deploy import cli
from hiwalk.deploy.cli import run_session
from hiwalk.deploy.loop import LoopConfig
from hiwalk.deploy.session import EXIT_CODES
from hiwalk.deploy.state_machine import State
from hiwalk.deploy.telemetry import read_events, read_meta
from hiwalk.hal.protocol import Version, VersionLayout
from hiwalk.mock.firmware import FirmwareIdentity

from .conftest import ROBOT, quick_options

MIN_VERSION = Version(0, 3, 3)


def everyone(**changes) -> dict[str, FirmwareIdentity]:
    return {j.name: FirmwareIdentity(**{"firmware": MIN_VERSION, "model": j.motor.model.name, **changes})
            for j in ROBOT.joints}


ACCEPTED = {
    "current layouts": ({}, False),
    "packed versions, nibble models": (everyone(version_layout=VersionLayout.PACKED, model_nibbles=True), False),
    "nothing reported, operator override": (everyone(firmware=None, hardware=None, model=None), True),
}


@pytest.mark.parametrize(("identities", "override"), ACCEPTED.values(), ids=ACCEPTED.keys())
def test_the_whole_deploy_runs_on_each_firmware_the_probe_accepts(policy_path, tmp_path, identities, override):
    options = quick_options(policy_path, tmp_path, mock_identities=identities, accept_unidentified_motors=override,
                            # 3 s: the unidentified probe waits out its timeouts and the listen before it (30 ms),
                            # the standing robot sagging at zero torque meanwhile: a longer ramp
                            loop=LoopConfig(ramp_min_s=0.6, damp_hold_s=0.06, duration_s=3.0))
    assert run_session(options) == EXIT_CODES["finished"]
    [folder] = tmp_path.iterdir()
    meta, events = read_meta(folder), read_events(folder)
    assert [t[1] for t in meta["transitions"]] == [s.value for s in (State.PASSIVE, State.RAMP, State.STAND,
                                                                      State.WALK, State.STOP, State.SIT,
                                                                      State.REST, State.DAMP)]
    [probe] = [e for e in events if e["kind"] == "probe"]
    assert all(m["identified"] is not override for m in probe["motors"].values())
    accepted = [e for e in events if e["kind"] == "unidentified_motors_accepted"]
    if override:
        assert meta["unidentified_motors_accepted"] == list(ROBOT.joint_names)
        assert accepted[0]["joints"] == list(ROBOT.joint_names)
    else:
        assert "unidentified_motors_accepted" not in meta and not accepted


REFUSED = {
    "wrong model": ({"r_knee": FirmwareIdentity(MIN_VERSION, "4538")}, "r_knee (can1 id 4) reports motor model 4538"),
    "old firmware": ({"waist_yaw": FirmwareIdentity(Version(0, 2, 9), "5047_36")},
                     "waist_yaw (can2 id 1) reports firmware 0.2.9"),
    "reports nothing": ({"r_elbow": FirmwareIdentity(None, None, hardware=None)},
                        "r_elbow (can3 id 4) answers state requests but reports no firmware version"),
    "older protocol": ({"l_hip_pitch": FirmwareIdentity(Version(3, 9, 1), "5047_36", older_protocol=True)},
                       "l_hip_pitch (can0 id 1) answers only HighTorque's older protocol"),
}


@pytest.mark.parametrize(("identities", "message"), REFUSED.values(), ids=REFUSED.keys())
def test_hiwalk_deploy_refuses_a_motor_robot_yaml_does_not_describe(policy_path, tmp_path, capsys, identities,
                                                                    message):
    assert run_session(quick_options(policy_path, tmp_path, mock_identities=identities)) == EXIT_CODES["hardware"]
    error = capsys.readouterr().err
    assert message in error and error.count("\n") == 1 and "no motor was enabled" in error
    [folder] = tmp_path.iterdir()
    meta = read_meta(folder)
    assert meta["exit"] == "hardware" and message in meta["message"]
    assert [t[1] for t in meta["transitions"]] == []  # the loop never left CONNECT: nothing was enabled


def test_the_override_flag_reaches_the_session(monkeypatch, tmp_path):
    seen = []
    monkeypatch.setattr(cli, "run_session", lambda options: seen.append(options) or 0)
    assert cli.main(["--mock", "--runs", str(tmp_path)]) == 0
    assert cli.main(["--mock", "--runs", str(tmp_path), "--accept-unidentified-motors"]) == 0
    assert [options.accept_unidentified_motors for options in seen] == [False, True]
