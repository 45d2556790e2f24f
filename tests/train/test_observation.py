"""The observation definition shared by training and deploy: sizes, term order, scaling, numpy/torch parity."""

from __future__ import annotations

import json
import math

import mujoco
import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from hiwalk.observation import (
    ACTOR_TERMS,
    CRITIC_TERMS,
    PRIVILEGED_TERMS,
    FrameStack,
    ObservationSpec,
    ObservationSpecError,
    actor_frame,
    advance_gait_phase,
    critic_frame,
    quat_to_rpy,
)


def slices(terms: tuple[tuple[str, int], ...]) -> dict[str, slice]:
    out, start = {}, 0
    for name, dim in terms:
        out[name] = slice(start, start + dim)
        start += dim
    return out


ACTOR = slices(ACTOR_TERMS)


def quat_from_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    quat = np.zeros(4)
    # extrinsic X, Y, Z: R = Rz(yaw) Ry(pitch) Rx(roll)
    mujoco.mju_euler2Quat(quat, np.array([roll, pitch, yaw]), "XYZ")
    return quat


def inputs(rng: np.random.Generator, n: int = 3) -> dict[str, np.ndarray]:
    quats = np.stack([quat_from_rpy(*rng.uniform(-1.0, 1.0, 3)) for _ in range(n)])
    return dict(phase=rng.uniform(0, 1, n), command=rng.normal(size=(n, 3)), joint_pos_rel=rng.normal(size=(n, 14)),
                joint_vel=rng.normal(size=(n, 14)), last_action=rng.normal(size=(n, 14)),
                base_ang_vel=rng.normal(size=(n, 3)), base_quat=quats)


@pytest.mark.parametrize(("layout", "actor", "critic"), [("paper", 795, 276), ("lean", 53, 92)])
def test_layout_dimensions(layout: str, actor: int, critic: int) -> None:
    spec = ObservationSpec(layout=layout)
    assert (spec.actor_dim, spec.critic_dim) == (actor, critic)
    assert spec.actor_frame_dim == sum(d for _, d in ACTOR_TERMS) == 53
    assert spec.critic_frame_dim == sum(d for _, d in CRITIC_TERMS) == 92


def test_actor_frame_puts_each_term_in_its_slot_scaled() -> None:
    spec = ObservationSpec()
    values = inputs(np.random.default_rng(0))
    frame = actor_frame(np, spec, **values)
    assert frame.shape == (3, 53)
    angle = 2 * math.pi * values["phase"]
    np.testing.assert_allclose(frame[:, ACTOR["phase_sin"]][:, 0], np.sin(angle))
    np.testing.assert_allclose(frame[:, ACTOR["phase_cos"]][:, 0], np.cos(angle))
    np.testing.assert_allclose(frame[:, ACTOR["command"]], values["command"] * np.array(spec.scales["command"]))
    for name, key in (("joint_pos", "joint_pos_rel"), ("joint_vel", "joint_vel"), ("last_action", "last_action"),
                      ("base_ang_vel", "base_ang_vel")):
        np.testing.assert_allclose(frame[:, ACTOR[name]], values[key] * spec.scales[name])
    np.testing.assert_allclose(frame[:, ACTOR["base_rpy"]], quat_to_rpy(np, values["base_quat"]))


def test_numpy_and_torch_build_the_same_frame() -> None:
    spec = ObservationSpec(scales={"joint_vel": 0.1, "command": (1.0, 3.0, 0.5)})
    values = inputs(np.random.default_rng(1))
    expected = actor_frame(np, spec, **values)
    got = actor_frame(torch, spec, **{k: torch.tensor(v, dtype=torch.float64) for k, v in values.items()})
    np.testing.assert_allclose(got.numpy(), expected, atol=1e-12)


@settings(max_examples=50, deadline=None)
@given(st.floats(-3.1, 3.1), st.floats(-1.5, 1.5), st.floats(-3.1, 3.1))
def test_rpy_inverts_mujoco_euler(roll: float, pitch: float, yaw: float) -> None:
    rpy = quat_to_rpy(np, quat_from_rpy(roll, pitch, yaw))
    np.testing.assert_allclose(rpy, [roll, pitch, yaw], atol=1e-6)


def test_a_walking_gait_clock_runs_and_wraps_into_the_unit_interval() -> None:
    phase = np.array([0.0, 0.25, 0.9, 0.99])
    for clock in ("holds", "runs"):
        later = advance_gait_phase(np, phase, 0.04, np.zeros(4, bool), clock)
        np.testing.assert_allclose(later, [0.04, 0.29, 0.94, 0.03], atol=1e-12)


def test_a_holding_clock_runs_to_the_next_double_support_under_standing_and_stays_there() -> None:
    standing = np.ones(4, bool)
    later = advance_gait_phase(np, np.array([0.0, 0.25, 0.9, 0.99]), 0.04, standing, "holds")
    np.testing.assert_allclose(later, [0.0, 0.29, 0.94, 0.0], atol=1e-12)
    phase = np.array([0.3, 0.7])
    for _ in range(30):  # 30 steps of 0.04 cycles: past the end of the step under way, then held
        phase = advance_gait_phase(np, phase, 0.04, standing[:2], "holds")
    assert phase.tolist() == [0.5, 0.0]  # the next double support: the left leg steps next, then the right
    # a walking command restarts it from there
    np.testing.assert_allclose(advance_gait_phase(np, phase, 0.04, ~standing[:2], "holds"), [0.54, 0.04])
    # a step held at its end stays held, however long the gap (a deploy's missed periods)
    assert advance_gait_phase(np, 0.3, 2.7, True, "holds") == 0.5


def test_a_running_clock_ignores_standing() -> None:
    later = advance_gait_phase(np, np.array([0.0, 0.99]), 0.04, np.ones(2, bool), "runs")
    np.testing.assert_allclose(later, [0.04, 0.03], atol=1e-12)


def test_the_gait_clock_is_the_same_in_torch() -> None:
    phase = torch.tensor([0.0, 0.25, 0.99, 0.5])
    standing = torch.tensor([True, True, True, False])
    later = advance_gait_phase(torch, phase, 0.04, standing, "holds")
    np.testing.assert_allclose(later.numpy(), [0.0, 0.29, 0.0, 0.54], atol=1e-6)


def test_critic_frame_appends_privileged_terms_after_the_clean_actor_frame() -> None:
    spec = ObservationSpec()
    clean = np.arange(53.0)[None]
    privileged = {name: np.full((1, dim), float(i + 1)) for i, (name, dim) in enumerate(PRIVILEGED_TERMS)}
    frame = critic_frame(np, spec, clean, **privileged)
    assert frame.shape == (1, 92)
    np.testing.assert_array_equal(frame[0, :53], clean[0])
    for i, (name, sl) in enumerate(slices(CRITIC_TERMS).items()):
        if i >= len(ACTOR_TERMS):
            np.testing.assert_allclose(frame[0, sl], (i - len(ACTOR_TERMS) + 1) * spec.scales.get(name, 1.0))
    del privileged["friction"]
    with pytest.raises(ObservationSpecError, match="friction"):
        critic_frame(np, spec, clean, **privileged)


@pytest.mark.parametrize("xp", [np, torch])
def test_frame_stack_keeps_oldest_first_and_resets_per_env(xp: object) -> None:
    stack = FrameStack(xp, num_envs=2, frames=3, dim=2)
    for value in (1.0, 2.0, 3.0, 4.0):
        flat = stack.push(xp.ones((2, 2), dtype=xp.float32) * value)
    assert tuple(flat.shape) == (2, 6)
    np.testing.assert_array_equal(np.asarray(flat)[0], [2, 2, 3, 3, 4, 4])
    stack.reset(xp.asarray([1]), xp.ones((1, 2), dtype=xp.float32) * 9.0)
    np.testing.assert_array_equal(np.asarray(stack.flat), [[2, 2, 3, 3, 4, 4], [9, 9, 9, 9, 9, 9]])


def test_noise_vector_is_amplitude_times_scale_per_value() -> None:
    spec = ObservationSpec(noise={"joint_vel": 0.5})
    noise = np.array(spec.noise_vector())
    assert noise.shape == (53,)
    np.testing.assert_allclose(noise[ACTOR["joint_vel"]], 0.5 * spec.scales["joint_vel"])
    assert np.count_nonzero(noise) == 14


def test_spec_round_trips_through_json_metadata() -> None:
    spec = ObservationSpec(layout="lean", scales={"command": (1.0, 2.0, 3.0)}, noise={"joint_pos": 0.01})
    again = ObservationSpec.from_dict(json.loads(json.dumps(spec.to_dict())))
    assert again == spec
    assert (again.actor_dim, again.critic_dim) == (53, 92)


@pytest.mark.parametrize(("kwargs", "field"), [
    (dict(layout="tiny"), "observation.layout"),
    (dict(actor_frames=0), "observation.actor_frames"),
    (dict(scales={"joint_vel": "fast"}), "observation.scales.joint_vel"),
    (dict(scales={"command": (1.0, 2.0)}), "observation.scales.command"),
    (dict(scales={"elbow": 1.0}), "observation.scales.elbow"),
    (dict(noise={"base_lin_vel": 0.1}), "observation.noise.base_lin_vel"),
    (dict(noise={"joint_pos": -0.1}), "observation.noise.joint_pos"),
])
def test_bad_spec_names_the_field(kwargs: dict, field: str) -> None:
    with pytest.raises(ObservationSpecError, match=f"^{field}: "):
        ObservationSpec(**kwargs)


def test_metadata_from_other_code_is_refused() -> None:
    data = ObservationSpec().to_dict()
    data["actor_terms"] = [["phase_sin", 1]]
    with pytest.raises(ObservationSpecError, match="actor_terms"):
        ObservationSpec.from_dict(data)
