"""The robot's visual geometry (visuals.yaml): primitive shapes for rendering only, apart from the description.

A policy is bound to the description hash of robot.yaml and kinematics.yaml; the shapes a viewer draws are no
part of it, so they live in a file of their own beside robot.yaml, and `python -m hiwalk.description`
generates them into the MJCF as geoms that neither collide nor weigh anything (each body keeps the inertia
kinematics.yaml gives it). A description without visuals.yaml renders its collision boxes instead.

    colors: {left: [r, g, b, a], ...}          # named colours, each component in [0, 1]
    links:
      l_knee_link:                             # a link of kinematics.yaml
        - {type: capsule, radius: 0.03, fromto: [x1, y1, z1, x2, y2, z2], color: left}
        - {type: box, size: [x, y, z], pos: [x, y, z], color: joint}     # full edge lengths
        - {type: sphere, radius: 0.02, pos: [x, y, z], color: joint}
        - {type: cylinder, radius: 0.03, fromto: [...], color: joint}

Lengths are in metres in the link's frame. The URDF gets the same shapes as <visual> elements; URDF has no
capsule, so a capsule there is a cylinder between two spheres.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from hiwalk.robot_file import RobotConfigError
from hiwalk.schema import describe_validation_error

VISUALS_FILE = "visuals.yaml"
VISUAL_GROUP = 2      # MuJoCo's geom group of the visual shapes: drawn by default
COLLISION_GROUP = 3   # the collision boxes' group when there are visuals: hidden by default, a toggle away

Length = Annotated[float, Field(gt=0)]
Vector = tuple[float, float, float]
Unit = Annotated[float, Field(ge=0, le=1)]


class _Shape(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)
    color: str


class Box(_Shape):
    type: Literal["box"]
    size: tuple[Length, Length, Length]
    pos: Vector = (0.0, 0.0, 0.0)


class Sphere(_Shape):
    type: Literal["sphere"]
    radius: Length
    pos: Vector = (0.0, 0.0, 0.0)


class Segment(_Shape):
    """A capsule or a cylinder between two points."""

    type: Literal["capsule", "cylinder"]
    radius: Length
    fromto: tuple[float, float, float, float, float, float]

    @model_validator(mode="after")
    def _ends_apart(self) -> Segment:
        if self.fromto[:3] == self.fromto[3:]:
            raise ValueError("fromto: expected two different end points")
        return self


Shape = Annotated[Box | Sphere | Segment, Field(discriminator="type")]


class Visuals(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)
    colors: dict[str, tuple[Unit, Unit, Unit, Unit]]
    links: dict[str, list[Shape]]

    @model_validator(mode="after")
    def _colors_named(self) -> Visuals:
        for link, shapes in self.links.items():
            for i, shape in enumerate(shapes):
                if shape.color not in self.colors:
                    raise ValueError(f"links.{link}[{i}].color: expected one of {sorted(self.colors)}, "
                                     f"got {shape.color!r}")
        return self


def read_visuals(directory: Path, link_names: list[str]) -> Visuals | None:
    """visuals.yaml of a robot description directory, checked against its links; None when there is none."""
    path = directory / VISUALS_FILE
    if not path.is_file():
        return None
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise RobotConfigError(f"{path}: not valid YAML ({str(exc).splitlines()[0]})") from None
    try:
        visuals = Visuals.model_validate(data)
    except ValidationError as exc:
        raise RobotConfigError(f"{path}: {describe_validation_error(exc, data)}") from None
    for link in visuals.links:
        if link not in link_names:
            raise RobotConfigError(f"{path}: links.{link}: not a link of kinematics.yaml")
    return visuals


def mjcf_geom(shape: Box | Sphere | Segment) -> dict[str, str]:
    """The MJCF attributes of one shape (its class and name are the caller's)."""
    def fmt(values: tuple[float, ...]) -> str:
        return " ".join(f"{v:.9g}" for v in values)

    attributes = {"type": shape.type, "material": f"visual_{shape.color}"}
    if isinstance(shape, Box):
        attributes |= {"size": fmt(tuple(v / 2 for v in shape.size)), "pos": fmt(shape.pos)}
    elif isinstance(shape, Sphere):
        attributes |= {"size": fmt((shape.radius,)), "pos": fmt(shape.pos)}
    else:
        attributes |= {"size": fmt((shape.radius,)), "fromto": fmt(shape.fromto)}
    return attributes


def urdf_shapes(shape: Box | Sphere | Segment) -> list[tuple[Vector, Vector, str, dict[str, float | Vector]]]:
    """The URDF visuals of one shape: (origin xyz, origin rpy, geometry element, its attributes) each."""
    if isinstance(shape, Box):
        return [(shape.pos, (0.0, 0.0, 0.0), "box", {"size": shape.size})]
    if isinstance(shape, Sphere):
        return [(shape.pos, (0.0, 0.0, 0.0), "sphere", {"radius": shape.radius})]
    start, end = shape.fromto[:3], shape.fromto[3:]
    axis = [b - a for a, b in zip(start, end, strict=True)]
    length = math.sqrt(sum(v * v for v in axis))
    middle = tuple((a + b) / 2 for a, b in zip(start, end, strict=True))
    # a URDF cylinder lies along its z axis: pitch it from z towards the segment, then yaw it round
    rpy = (0.0, math.acos(max(-1.0, min(1.0, axis[2] / length))), math.atan2(axis[1], axis[0]))
    parts = [(middle, rpy, "cylinder", {"radius": shape.radius, "length": length})]
    if shape.type == "capsule":
        parts += [(end_point, (0.0, 0.0, 0.0), "sphere", {"radius": shape.radius}) for end_point in (start, end)]
    return parts
