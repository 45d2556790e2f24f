"""hiwalk-sysid on walking runs: the contact-free cycles are the ones whose joints' subtrees touch nothing and
slip, the integrated inverse-dynamics fit gives back a hidden motor model of a free-floating robot, and a walking
run it cannot use is refused in one line."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import mujoco
import numpy as np
import pytest

from hiwalk.deploy.loop import LoopConfig
from hiwalk.deploy.session import SessionOptions
from hiwalk.robot import load_robot
from hiwalk.sysid.cli import main as sysid_main
from hiwalk.sysid.runs import WalkingLog
from hiwalk.sysid.walking import FOOT_CLEARANCE_M, cycle_terms, rigid_model
from hiwalk.sysid.walking_fit import identify_walking
from hiwalk.sysid.wire import wire_gains
from tests.sysid.sessions import recorded_run

ROBOT = load_robot()
NAMES = ROBOT.joint_names
LEFT_LEG = [i for i, n in enumerate(NAMES) if n.startswith("l_") and ("hip" in n or "knee" in n or "ankle" in n)]
RIGHT_LEG = [i for i, n in enumerate(NAMES) if n.startswith("r_") and ("hip" in n or "knee" in n or "ankle" in n)]
UPPER = [i for i in range(len(NAMES)) if i not in LEFT_LEG + RIGHT_LEG]
# the left foot well off the floor: hip forward, knee bent
LIFTED = ROBOT.array("default_position") + np.isin(NAMES, ["l_hip_pitch"]) * -0.5 + np.isin(NAMES, ["l_knee"]) * 0.9


def _moving_log(start: np.ndarray, velocity: np.ndarray, rows: int = 6) -> WalkingLog:
    times = 0.02 * np.arange(rows)
    positions = start + times[:, None] * velocity
    velocities = np.tile(velocity, (rows, 1))
    return WalkingLog("synthetic", times, positions, positions, velocities, np.zeros_like(positions),
                      np.tile([1.0, 0.0, 0.0, 0.0], (rows, 1)), np.zeros((rows, 3)), ROBOT.description_hash)


def test_a_leg_counts_only_while_its_foot_is_in_the_air_and_a_joint_only_while_it_slips():
    model = rigid_model(ROBOT)
    velocity = np.full(len(NAMES), 0.3)
    lifted = cycle_terms(model, ROBOT, _moving_log(LIFTED, velocity))
    left, right = lifted.foot_heights[0]
    assert left - right > FOOT_CLEARANCE_M  # the pose does what the test needs
    assert lifted.free[:, LEFT_LEG].all() and lifted.free[:, UPPER].all()
    assert not lifted.free[:, RIGHT_LEG].any()  # its foot is the lower one: on the floor

    standing = cycle_terms(model, ROBOT, _moving_log(ROBOT.array("default_position"), velocity))
    assert not standing.free[:, LEFT_LEG + RIGHT_LEG].any() and standing.free[:, UPPER].all()

    slow = velocity.copy()
    slow[NAMES.index("l_elbow")] = 0.01  # below MIN_SPEED: it may stick
    still = cycle_terms(model, ROBOT, _moving_log(LIFTED, slow))
    assert not still.free[:, NAMES.index("l_elbow")].any() and still.free[:, NAMES.index("r_elbow")].all()

    lost = _moving_log(LIFTED, velocity)
    lost.positions[2, 0] = lost.gyros[4, 1] = np.nan  # a lost reply, a lost IMU sample
    gaps = cycle_terms(model, ROBOT, lost).free
    assert not gaps[[1, 2, 3, 4]].any() and gaps[0, UPPER].all()

    reversing = _moving_log(LIFTED, velocity)
    elbow = NAMES.index("r_elbow")
    reversing.positions[:, elbow] = LIFTED[elbow] - 0.3 * reversing.times  # moves back between forward readings
    assert not cycle_terms(model, ROBOT, reversing).free[:, elbow].any()


HIDDEN = {"5047_36": {"armature": 0.02, "damping": 0.2, "frictionloss": 0.08, "gain": 1.1, "delay_steps": 6},
          "4438_32": {"armature": 0.006, "damping": 0.05, "frictionloss": 0.05, "gain": 0.9, "delay_steps": 4},
          "4538": {"armature": 0.014, "damping": 0.15, "frictionloss": 0.12, "gain": 1.05, "delay_steps": 9}}


def _free_floating_log(seconds: float) -> WalkingLog:
    """The robot in free fall (no floor), left foot up, every joint's target a sum of sines held for 20 ms;
    the motors explicit PD at 1 kHz with HIDDEN's gain and delay, the joints HIDDEN's armature, damping and
    friction: what the walking fit assumes, with nothing of the fit's own code in it."""
    spec = mujoco.MjSpec.from_file(str(ROBOT.mjcf_path))
    for joint in ROBOT.joints:
        element, truth = spec.joint(joint.name), HIDDEN[joint.motor.model.name]
        element.armature, element.frictionloss = truth["armature"], truth["frictionloss"]
        element.damping[0] = truth["damping"]
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    spec.option.timestep, spec.option.integrator = 0.001, mujoco.mjtIntegrator.mjINT_EULER
    model = spec.compile()
    model.actuator_gainprm[:] = 0.0
    model.actuator_gainprm[:, 0], model.actuator_biasprm[:], model.actuator_ctrllimited[:] = 1.0, 0.0, 0
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("default").id)
    qpos = np.array([model.joint(n).qposadr[0] for n in NAMES])
    dofs = np.array([model.joint(n).dofadr[0] for n in NAMES])
    actuators = np.array([model.actuator(n).id for n in NAMES])
    data.qpos[qpos] = LIFTED
    kp, kd = wire_gains(ROBOT)
    gain = np.array([HIDDEN[j.motor.model.name]["gain"] for j in ROBOT.joints])
    delay = np.array([HIDDEN[j.motor.model.name]["delay_steps"] for j in ROBOT.joints])
    frequencies = 0.5 + 0.11 * np.arange(len(NAMES))
    sensors = [model.sensor(name) for name in ("imu_quat", "imu_gyro")]
    sent: list[np.ndarray] = []
    rows: list[tuple] = []
    for step in range(int(seconds * 1000)):
        if step % 20 == 0:
            mujoco.mj_forward(model, data)
            quat, gyro = (data.sensordata[s.adr[0]:s.adr[0] + s.dim[0]].copy() for s in sensors)
            target = LIFTED + 0.12 * np.sin(2 * np.pi * frequencies * data.time)
            rows.append((data.time, target, data.qpos[qpos].copy(), data.qvel[dofs].copy(), quat, gyro))
            sent.append(target)
        # each joint acts on the target sent `delay` steps ago (the one before it until then)
        acting = np.array([sent[max((step - d) // 20, 0)][j] if step >= d else sent[0][j]
                           for j, d in enumerate(delay)])
        data.ctrl[actuators] = gain * (kp * (acting - data.qpos[qpos]) - kd * data.qvel[dofs])
        mujoco.mj_step(model, data)
    times, targets, positions, velocities, quats, gyros = (np.array(c) for c in zip(*rows, strict=True))
    return WalkingLog("free-floating", times, targets, positions, velocities, np.zeros_like(positions), quats,
                      gyros, ROBOT.description_hash)


def test_the_walking_fit_gives_back_the_motors_of_a_free_floating_robot():
    log = _free_floating_log(3.0)
    log.velocities[70, 3] = log.quaternions[100, 0] = np.nan  # what is lost leaves its cycles out, nothing else
    fit = identify_walking(ROBOT, [log])
    for model in ("5047_36", "4538"):
        truth, got = HIDDEN[model], fit.values[model]
        for term in ("armature", "damping", "frictionloss", "gain"):
            assert got[term] == pytest.approx(truth[term], rel=0.1), (model, term)
        assert got["delay"] == pytest.approx(truth["delay_steps"] * 0.001, abs=0.0005), model
    # the swinging ankle rides on a shank that every knee and hip step jerks (docs/sysid.md): its friction is
    # within the walking floor, its armature, damping and gain are not asked for here
    assert fit.values["4438_32"]["frictionloss"] == pytest.approx(HIDDEN["4438_32"]["frictionloss"], rel=0.3)
    assert np.nanmax(fit.torque_rms_after) < 0.2 * np.nanmax(fit.torque_rms_before)


@pytest.fixture(scope="module")
def walking_run(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("walking")
    options = SessionOptions(mock=True, lockstep=True, command="0.3,0,0", runs=tmp,
                             can=",".join(f"sysid-walk-test-{p}" for p in ROBOT.can.ports),
                             stand_time=0.3, rest_time=0.0,
                             loop=LoopConfig(ramp_min_s=0.6, damp_hold_s=0.06, duration_s=2.5))
    return recorded_run(options)


def _one_error_line(caplog) -> str:
    lines = [r.getMessage() for r in caplog.records if r.levelname == "ERROR"]
    assert len(lines) == 1 and "\n" not in lines[0] and lines[0].startswith("hiwalk-sysid: ")
    return lines[0]


def test_a_walking_run_of_another_robot_description_is_refused_in_one_line(walking_run, tmp_path, caplog):
    copy = tmp_path / "other"
    shutil.copytree(walking_run, copy)
    meta = json.loads((copy / "meta.json").read_text())
    meta["description_hash"] = "0" * 16
    (copy / "meta.json").write_text(json.dumps(meta))
    assert sysid_main([str(copy), "--out", str(tmp_path / "fit")]) == 2
    assert "another robot description" in _one_error_line(caplog)


def test_a_walking_run_too_short_for_a_motor_model_is_refused_in_one_line(walking_run, tmp_path, caplog):
    assert sysid_main([str(walking_run), "--seconds", "0.1", "--out", str(tmp_path / "fit")]) == 2
    assert "contact-free cycles" in _one_error_line(caplog)
    assert not (tmp_path / "fit" / "identified.yaml").exists()


def test_a_walking_run_without_the_motors_torques_is_refused_in_one_line(walking_run, tmp_path, caplog):
    copy = tmp_path / "old"
    shutil.copytree(walking_run, copy)
    for chunk in sorted((copy / "cycles").glob("*.npz")):
        with np.load(chunk) as fields:
            kept = {k: fields[k] for k in fields.files if k != "torque"}
        np.savez(chunk, **kept)
    assert sysid_main([str(copy), "--out", str(tmp_path / "fit")]) == 2
    assert "torque" in _one_error_line(caplog)
