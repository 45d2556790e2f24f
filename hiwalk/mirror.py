"""The robot's left-right mirror: how a state of one side reads as the same state of the other.

Reflecting the world in the robot's sagittal (x-z) plane, S = diag(1, -1, 1), turns a joint rotating by q
about axis a into a joint rotating by -q about S a. So a left joint whose right partner turns about +-S a has
the mirrored angle -+q: a pitch joint keeps its sign, a roll or yaw joint flips it. Partners are named alike
but for their `l_` / `r_` prefix; a joint without one (a waist yaw) is its own partner.

A policy that is symmetric by construction (`hiwalk.train.models.MirroredRNNModel`) runs its network on the
observation and on its mirror image, and averages the actions with the mirror image's mirrored back.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hiwalk.observation import ACTOR_TERMS, ObservationSpec
from hiwalk.robot import Joint

SIDE_PREFIXES = ("l_", "r_")
SAGITTAL_REFLECTION = np.diag([1.0, -1.0, 1.0])
AXIS_TOLERANCE = 1e-6

# How each actor term reads in the mirror world. The gait clock moves half a cycle (the other leg's step:
# sin and cos change sign); a velocity keeps x and flips y; an angular velocity or roll-pitch-yaw, a pseudo-
# vector, flips x and z; joint terms take the joints' own mirror.
_TERM_SIGNS: dict[str, tuple[float, ...]] = {
    "phase_sin": (-1.0,), "phase_cos": (-1.0,), "command": (1.0, -1.0, -1.0),
    "base_ang_vel": (-1.0, 1.0, -1.0), "base_rpy": (-1.0, 1.0, -1.0),
}
_JOINT_TERMS = frozenset({"joint_pos", "joint_vel", "last_action"})


class MirrorError(ValueError):
    """A robot description or observation layout that has no left-right mirror; the message names why."""


@dataclass(frozen=True)
class Mirror:
    """A signed permutation: `mirrored[..., i] = sign[i] * values[..., index[i]]`."""

    index: tuple[int, ...]
    sign: tuple[float, ...]

    def __call__(self, xp: Any, values: Any) -> Any:
        sign = np.asarray(self.sign, dtype=np.float32)
        if xp.__name__ == "torch":
            return values[..., list(self.index)] * xp.as_tensor(sign, dtype=values.dtype, device=values.device)
        return values[..., list(self.index)] * sign.astype(values.dtype)

    def tiled(self, copies: int) -> Mirror:
        """The same mirror on `copies` blocks side by side (a frame history, oldest first)."""
        size = len(self.index)
        return Mirror(tuple(i + block * size for block in range(copies) for i in self.index),
                      self.sign * copies)


def joint_mirror(joints: Sequence[Joint]) -> Mirror:
    """The mirror of joint values in the order of `joints` (the policy's action order)."""
    position = {joint.name: i for i, joint in enumerate(joints)}
    index, sign = [], []
    for joint in joints:
        partner_name = _partner(joint.name)
        if partner_name not in position:
            raise MirrorError(f"joint {joint.name}: its mirror partner {partner_name} is not among the joints "
                              f"{', '.join(position)}")
        partner = joints[position[partner_name]]
        alignment = float(np.dot(partner.axis, SAGITTAL_REFLECTION @ np.asarray(joint.axis)))
        if abs(abs(alignment) - 1.0) > AXIS_TOLERANCE:
            raise MirrorError(f"joint {joint.name}: axis {list(joint.axis)} mirrors to "
                              f"{(SAGITTAL_REFLECTION @ np.asarray(joint.axis)).tolist()}, but {partner.name} "
                              f"turns about {list(partner.axis)} (expected the same or its opposite)")
        joint_sign = -1.0 if alignment > 0 else 1.0
        if abs(partner.default_position - joint_sign * joint.default_position) > AXIS_TOLERANCE:
            raise MirrorError(f"joint {joint.name}: default position {joint.default_position} does not mirror "
                              f"{partner.name}'s {partner.default_position}")
        index.append(position[partner_name])
        sign.append(joint_sign)
    return Mirror(tuple(index), tuple(sign))


def actor_mirror(spec: ObservationSpec, joints: Mirror) -> Mirror:
    """The mirror of the actor's whole observation (its frame history) under the joint mirror `joints`."""
    index: list[int] = []
    sign: list[float] = []
    start = 0
    for name, dim in ACTOR_TERMS:
        if name in _JOINT_TERMS:
            if len(joints.index) != dim:
                raise MirrorError(f"observation term {name}: {dim} values, but the joint mirror has "
                                  f"{len(joints.index)}")
            index += [start + i for i in joints.index]
            sign += joints.sign
        else:
            index += range(start, start + dim)
            sign += _TERM_SIGNS[name]
        start += dim
    scales = spec.scale_vector(ACTOR_TERMS)
    unequal = [i for i, j in enumerate(index) if scales[i] != scales[j]]
    if unequal:
        raise MirrorError(f"observation.scales: value {unequal[0]} of the actor frame is scaled "
                          f"{scales[unequal[0]]}, its mirror {scales[index[unequal[0]]]}; a mirrored policy "
                          "needs both alike")
    return Mirror(tuple(index), tuple(sign)).tiled(spec.actor_frames)  # type: ignore[arg-type]


def _partner(name: str) -> str:
    for own, other in (SIDE_PREFIXES, SIDE_PREFIXES[::-1]):
        if name.startswith(own):
            return other + name[len(own):]
    return name
