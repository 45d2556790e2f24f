"""The left-right mirror of joints and observations: read from the robot description, checked against physics."""

import dataclasses

import mujoco
import numpy as np
import pytest

from hiwalk.mirror import Mirror, MirrorError, actor_mirror, joint_mirror
from hiwalk.observation import ACTOR_TERMS, ObservationSpec
from hiwalk.robot import DEFAULT_ROBOT_DIR, load_robot

ROBOT = load_robot()
JOINTS = ROBOT.policy_joints
NAMES = ROBOT.policy_joint_names


def offsets() -> dict[str, int]:
    out, start = {}, 0
    for name, dim in ACTOR_TERMS:
        out[name] = start
        start += dim
    return out


def test_the_hi_s_joints_swap_sides_pitch_keeping_its_sign_and_roll_and_yaw_flipping_it():
    mirror = joint_mirror(JOINTS)
    for i, name in enumerate(NAMES):
        partner = NAMES[mirror.index[i]]
        assert partner == ("r_" + name[2:] if name.startswith("l_") else "l_" + name[2:])
        flips = any(part in name for part in ("roll", "yaw"))
        assert mirror.sign[i] == (-1.0 if flips else 1.0), name


def test_the_joint_mirror_is_the_reflection_of_the_robot_in_mujoco():
    """Bend every policy joint at random, mirror the angles: each body lands on its partner's reflection."""
    model = mujoco.MjModel.from_xml_path(str(DEFAULT_ROBOT_DIR / "hi.xml"))
    data = mujoco.MjData(model)
    mirror = joint_mirror(JOINTS)
    rng = np.random.default_rng(0)
    angles = np.array([j.default_position for j in JOINTS]) + rng.uniform(-0.4, 0.4, len(JOINTS))

    def body_positions(values: np.ndarray) -> dict[str, np.ndarray]:
        data.qpos[:] = model.qpos0
        for name, value in zip(NAMES, values, strict=True):
            data.qpos[model.joint(name).qposadr[0]] = value
        mujoco.mj_kinematics(model, data)
        return {model.body(b).name: data.xpos[b].copy() for b in range(1, model.nbody)}

    bent = body_positions(angles)
    defaults = np.array([j.default_position for j in JOINTS])
    mirrored = body_positions(defaults + mirror(np, angles - defaults))
    reflect = np.array([1.0, -1.0, 1.0])
    for body in ("l_foot_link", "r_foot_link", "l_knee_link", "r_ankle_pitch_link"):
        partner = ("r_" if body.startswith("l_") else "l_") + body[2:]
        # the model's own left-right offsets differ by under a centimetre, the bends by decimetres
        np.testing.assert_allclose(mirrored[partner], bent[body] * reflect, atol=0.01, err_msg=body)
    assert np.abs(bent["l_foot_link"] - body_positions(defaults)["l_foot_link"]).max() > 0.05


def test_a_partner_turning_about_an_unmirrored_axis_is_refused_by_name():
    tilted = [dataclasses.replace(j, axis=(0.0, 0.6, 0.8)) if j.name == "r_hip_roll" else j for j in JOINTS]
    with pytest.raises(MirrorError, match=r"joint l_hip_roll: axis .* r_hip_roll turns about \[0\.0, 0\.6, 0\.8\]"):
        joint_mirror(tilted)


def test_a_joint_without_its_partner_or_with_an_unmirrored_default_is_refused():
    with pytest.raises(MirrorError, match="joint l_shoulder_pitch: its mirror partner r_shoulder_pitch"):
        joint_mirror(JOINTS[:-1])
    leaning = [dataclasses.replace(j, default_position=0.1) if j.name == "l_hip_roll" else j for j in JOINTS]
    with pytest.raises(MirrorError, match=r"joint l_hip_roll: default position 0\.1 does not mirror r_hip_roll"):
        joint_mirror(leaning)


def test_the_actor_mirror_moves_the_clock_half_a_cycle_and_flips_lateral_terms():
    spec = ObservationSpec(layout="lean")
    mirror = actor_mirror(spec, joint_mirror(JOINTS))
    at = offsets()
    frame = np.arange(1.0, 54.0)
    out = mirror(np, frame)
    assert out[at["phase_sin"]] == -frame[at["phase_sin"]] and out[at["phase_cos"]] == -frame[at["phase_cos"]]
    np.testing.assert_array_equal(out[at["command"]:at["command"] + 3], frame[at["command"]:][:3] * [1, -1, -1])
    np.testing.assert_array_equal(out[at["base_ang_vel"]:][:3], frame[at["base_ang_vel"]:][:3] * [-1, 1, -1])
    np.testing.assert_array_equal(out[at["base_rpy"]:][:3], frame[at["base_rpy"]:][:3] * [-1, 1, -1])
    l_knee, r_knee = NAMES.index("l_knee"), NAMES.index("r_knee")
    for term in ("joint_pos", "joint_vel", "last_action"):
        assert out[at[term] + l_knee] == frame[at[term] + r_knee]
    np.testing.assert_array_equal(mirror(np, out), frame)  # a mirror twice is no mirror


def test_the_paper_layout_mirrors_every_frame_of_its_history_alike():
    mirror = actor_mirror(ObservationSpec(layout="paper"), joint_mirror(JOINTS))
    assert len(mirror.index) == 15 * 53
    history = np.random.default_rng(1).normal(size=(4, 15 * 53))
    frame_mirror = actor_mirror(ObservationSpec(layout="lean"), joint_mirror(JOINTS))
    np.testing.assert_array_equal(mirror(np, history).reshape(4, 15, 53),
                                  frame_mirror(np, history.reshape(4, 15, 53)))


def test_scales_that_differ_between_a_value_and_its_mirror_are_refused():
    per_joint = [2.0 if name == "r_knee" else 1.0 for name in NAMES]
    scales = {**ObservationSpec().scales, "joint_pos": tuple(per_joint)}
    l_knee = offsets()["joint_pos"] + NAMES.index("l_knee")
    with pytest.raises(MirrorError, match=rf"observation\.scales: value {l_knee} .* scaled 1\.0, its mirror 2\.0"):
        actor_mirror(ObservationSpec(scales=scales), joint_mirror(JOINTS))


def test_a_mirror_works_on_torch_tensors_as_on_numpy_arrays():
    torch = pytest.importorskip("torch")
    mirror = Mirror((1, 0, 2), (1.0, 1.0, -1.0))
    values = np.array([[1.0, 2.0, 3.0]], dtype=np.float32)
    np.testing.assert_array_equal(mirror(torch, torch.from_numpy(values)).numpy(), mirror(np, values))
    np.testing.assert_array_equal(mirror(np, values), [[2.0, 1.0, -3.0]])
