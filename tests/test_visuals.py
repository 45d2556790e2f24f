"""The Hi's visual geometry: drawn for every link, left and right told apart, invisible to physics and to the
description hash a policy is bound to, and refused in one line when visuals.yaml is malformed."""

from __future__ import annotations

import shutil

import mujoco
import numpy as np
import pytest
import yaml

from hiwalk.description import build_mjcf, read_kinematics, standing_keyframe
from hiwalk.robot import DEFAULT_ROBOT_DIR, RobotConfigError, load_robot
from hiwalk.visuals import COLLISION_GROUP, VISUAL_GROUP, VISUALS_FILE, read_visuals

ROBOT = load_robot()
LINKS = read_kinematics(ROBOT)
VISUALS = read_visuals(ROBOT.directory, [link.name for link in LINKS])


def compiled(with_visuals: bool) -> mujoco.MjModel:
    mjcf = build_mjcf(ROBOT, LINKS, VISUALS if with_visuals else None)
    return mujoco.MjModel.from_xml_string(standing_keyframe(ROBOT, mjcf))


def test_every_link_is_drawn_with_non_colliding_massless_geoms():
    model = mujoco.MjModel.from_xml_path(str(ROBOT.mjcf_path))
    visual = [g for g in range(model.ngeom) if model.geom_group[g] == VISUAL_GROUP]
    assert {model.body(model.geom_bodyid[g]).name for g in visual} == {link.name for link in LINKS}
    assert all(model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0 for g in visual)
    colliding = [g for g in range(model.ngeom) if model.geom_contype[g] or model.geom_conaffinity[g]]
    assert all(model.geom_group[g] == COLLISION_GROUP for g in colliding if model.geom_bodyid[g] != 0)


def test_left_and_right_limbs_have_their_own_colours():
    def colours(prefix: str) -> set[str]:
        return {shape.color for link, shapes in VISUALS.links.items() if link.startswith(prefix) for shape in shapes}

    left_only, right_only = colours("l_") - colours("r_"), colours("r_") - colours("l_")
    assert left_only and right_only
    for limb in ("hip_roll_link", "knee_link", "foot_link", "shoulder_roll_link", "elbow_link"):
        assert {shape.color for shape in VISUALS.links[f"l_{limb}"]} & left_only, limb
        assert {shape.color for shape in VISUALS.links[f"r_{limb}"]} & right_only, limb


def test_the_visuals_change_neither_the_physics_nor_the_standing_pose():
    bare, drawn = compiled(False), compiled(True)
    assert drawn.ngeom > bare.ngeom
    np.testing.assert_array_equal(drawn.key("default").qpos, bare.key("default").qpos)
    for field in ("body_mass", "body_inertia", "body_ipos", "body_iquat"):
        np.testing.assert_array_equal(getattr(drawn, field), getattr(bare, field), err_msg=field)
    runs = []
    for model in (bare, drawn):
        data = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, data, model.key("default").id)
        data.qvel[0:3] = (0.3, -0.2, 0.1)  # a shove, so that feet slide, lift and land again
        contacts = 0
        for step in range(round(1.0 / model.opt.timestep)):
            data.ctrl[:] = model.key("default").ctrl + 0.3 * np.sin(0.05 * step + np.arange(model.nu))
            mujoco.mj_step(model, data)
            contacts += data.ncon
        runs.append((data.qpos.copy(), contacts))
    (bare_qpos, bare_contacts), (drawn_qpos, drawn_contacts) = runs
    assert bare_contacts > 0 and drawn_contacts == bare_contacts
    np.testing.assert_array_equal(drawn_qpos, bare_qpos)


def test_the_description_hash_ignores_the_visuals(tmp_path):
    directory = tmp_path / "hi"
    shutil.copytree(DEFAULT_ROBOT_DIR, directory)
    data = yaml.safe_load((directory / VISUALS_FILE).read_text())
    data["colors"]["left"] = [1, 0, 0, 1]
    (directory / VISUALS_FILE).write_text(yaml.safe_dump(data))
    assert load_robot(directory).description_hash == ROBOT.description_hash
    (directory / VISUALS_FILE).unlink()
    assert load_robot(directory).description_hash == ROBOT.description_hash


def test_a_visual_geom_that_collides_is_refused_by_the_model_check(tmp_path):
    directory = tmp_path / "hi"
    shutil.copytree(DEFAULT_ROBOT_DIR, directory)
    mjcf = directory / "hi.xml"
    mjcf.write_text(mjcf.read_text().replace('name="l_knee_link_visual1" class="visual"',
                                             'name="l_knee_link_visual1" class="visual" contype="1"'))
    with pytest.raises(RobotConfigError, match=r"hi.xml: geom l_knee_link_visual1 is in the visual group .* collides"):
        load_robot(directory)


@pytest.mark.parametrize(("edit", "message"), [
    (lambda d: d["links"].update(l_knee=[]), r"links.l_knee: not a link of kinematics.yaml"),
    (lambda d: d["links"]["torso"][0].update(color="purple"), r"links.torso\[0\].color: expected one of"),
    (lambda d: d["links"]["torso"][0].update(type="cone"), r"links.torso\[0\]: .*tags: 'box', 'sphere', 'capsule'"),
    (lambda d: d["links"]["l_knee_link"][1].update(radius=-0.03), r"links.l_knee_link\[1\].radius: expected"),
    (lambda d: d["links"]["l_knee_link"][1].update(fromto=[0, 0, 0, 0, 0, 0]), r"fromto: expected two different"),
    (lambda d: d["links"]["pelvis"][0].update(size=[0.1, 0.1]), r"links.pelvis\[0\].size"),
    (lambda d: d["colors"].update(left=[1.5, 0, 0, 1]), r"colors.left\[0\]: expected"),
    (lambda d: d.update(colours={}), r"colours: unknown field"),
])
def test_a_malformed_visuals_file_is_a_one_line_error(tmp_path, edit, message):
    data = yaml.safe_load((DEFAULT_ROBOT_DIR / VISUALS_FILE).read_text())
    edit(data)
    (tmp_path / VISUALS_FILE).write_text(yaml.safe_dump(data))
    with pytest.raises(RobotConfigError, match=message) as error:
        read_visuals(tmp_path, [link.name for link in LINKS])
    assert str(error.value).startswith(f"{tmp_path / VISUALS_FILE}: ") and "\n" not in str(error.value)


def test_the_urdf_draws_the_same_shapes_where_the_mjcf_does():
    import pinocchio as pin

    model = mujoco.MjModel.from_xml_path(str(ROBOT.mjcf_path))
    data = mujoco.MjData(model)
    pose = np.linspace(-0.4, 0.4, len(ROBOT.joint_names))
    data.qpos[:7] = (0, 0, 0.6, 1, 0, 0, 0)
    data.qpos[7:] = pose
    mujoco.mj_kinematics(model, data)
    shown = [g for g in range(model.ngeom) if model.geom_group[g] == VISUAL_GROUP]
    drawn, drawn_z = data.geom_xpos[shown], data.geom_xmat[shown].reshape(-1, 3, 3)[:, :, 2]

    pin_model = pin.buildModelFromUrdf(str(ROBOT.urdf_path), pin.JointModelFreeFlyer())
    visuals = pin.buildGeomFromUrdf(pin_model, str(ROBOT.urdf_path), pin.GeometryType.VISUAL)
    pin_data, geometry_data = pin_model.createData(), pin.GeometryData(visuals)
    pin.updateGeometryPlacements(pin_model, pin_data, visuals, geometry_data,
                                 np.concatenate([[0, 0, 0.6, 0, 0, 0, 1], pose]))
    centres = np.array([placement.translation for placement in geometry_data.oMg])
    z_axes = np.array([placement.rotation[:, 2] for placement in geometry_data.oMg])
    # a capsule is a cylinder and two spheres there: every MJCF shape's centre has a URDF shape on it, its axis
    # along the same line
    assert len(centres) > len(drawn)
    distance = np.linalg.norm(drawn[:, None] - centres[None], axis=2)
    assert distance.min(axis=1).max() < 1e-6
    match = distance.argmin(axis=1)
    np.testing.assert_allclose(np.abs((drawn_z * z_axes[match]).sum(axis=1)), 1.0, atol=1e-6)
