"""The robot-type registry: pydantic models for robots.yaml and the loader.

Frames and units: metres; robot frame x forward, y left, z up, origin on the floor under the
robot centre. Every robot type has exactly `NUM_KEYPOINTS` named keypoints, so the detector's
keypoint head has a fixed width; names differ per type, index order is the file order.
"""

from __future__ import annotations

from functools import cached_property
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
import yaml
from pydantic import Field, field_validator, model_validator

from fleetsight.common.settings import FrozenModel

NUM_KEYPOINTS = 22
DEFAULT_REGISTRY_PATH = Path(__file__).with_name("robots.yaml")

Vec3 = tuple[float, float, float]
RGB = tuple[
    Annotated[int, Field(ge=0, le=255)],
    Annotated[int, Field(ge=0, le=255)],
    Annotated[int, Field(ge=0, le=255)],
]


class BoxPrimitive(FrozenModel):
    """An axis-aligned box in its own frame; `size` is the full extent (x, y, z) in metres."""

    shape: Literal["box"]
    name: str
    size: tuple[
        Annotated[float, Field(gt=0)], Annotated[float, Field(gt=0)], Annotated[float, Field(gt=0)]
    ]
    xyz: Vec3
    rpy_deg: Vec3 = (0.0, 0.0, 0.0)
    material: str


class CylinderPrimitive(FrozenModel):
    """A cylinder of `radius` and `length` (metres) along robot axis `axis`, then rotated by
    `rpy_deg`.

    Rendered as a prism with `segments` sides whose faces touch the true cylinder, with one
    face centred on each of the four directions perpendicular to the axis (so a wheel has a
    flat top, and a keypoint on the true surface also lies on the rendered one).
    """

    shape: Literal["cylinder"]
    name: str
    radius: Annotated[float, Field(gt=0)]
    length: Annotated[float, Field(gt=0)]
    axis: Literal["x", "y", "z"] = "z"
    segments: Annotated[int, Field(ge=8, le=64, multiple_of=4)] = 12
    xyz: Vec3
    rpy_deg: Vec3 = (0.0, 0.0, 0.0)
    material: str


Primitive = Annotated[BoxPrimitive | CylinderPrimitive, Field(discriminator="shape")]


class Keypoint(FrozenModel):
    name: str
    xyz: Vec3


class RobotType(FrozenModel):
    """One robot type: identity, mesh, keypoints and skeleton."""

    class_id: Annotated[int, Field(ge=0)]
    name: str
    description: str = ""
    drive: Literal["mecanum", "omni", "differential"]
    primitives: list[Primitive] = Field(min_length=1)
    keypoints: list[Keypoint]
    skeleton: list[tuple[str, str]]
    # Edges appended to `skeleton`, so entries can share a base skeleton through a YAML anchor.
    extra_skeleton: list[tuple[str, str]] = []

    @field_validator("keypoints")
    @classmethod
    def _exactly_22_unique(cls, keypoints: list[Keypoint]) -> list[Keypoint]:
        if len(keypoints) != NUM_KEYPOINTS:
            raise ValueError(f"expected {NUM_KEYPOINTS} keypoints, got {len(keypoints)}")
        names = [k.name for k in keypoints]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise ValueError(f"duplicate keypoint names: {duplicates}")
        return keypoints

    @model_validator(mode="after")
    def _edges_and_names_consistent(self) -> RobotType:
        names = set(self.keypoint_names)
        seen: set[frozenset[str]] = set()
        for a, b in self.edges:
            if a not in names or b not in names:
                raise ValueError(f"{self.name}: skeleton edge ({a}, {b}) names an unknown keypoint")
            if a == b or frozenset((a, b)) in seen:
                raise ValueError(f"{self.name}: skeleton edge ({a}, {b}) is a loop or a duplicate")
            seen.add(frozenset((a, b)))
        primitive_names = [p.name for p in self.primitives]
        if len(set(primitive_names)) != len(primitive_names):
            raise ValueError(f"{self.name}: duplicate primitive names")
        return self

    @property
    def edges(self) -> list[tuple[str, str]]:
        return list(self.skeleton) + list(self.extra_skeleton)

    @property
    def keypoint_names(self) -> list[str]:
        return [k.name for k in self.keypoints]

    def keypoints_xyz(self) -> np.ndarray:
        """Keypoints in the robot frame, (22, 3) float64, metres (a fresh copy)."""
        return np.array([k.xyz for k in self.keypoints], dtype=np.float64)

    def skeleton_indices(self) -> np.ndarray:
        """Skeleton edges as keypoint indices, (E, 2) int64."""
        index = {n: i for i, n in enumerate(self.keypoint_names)}
        return np.array([(index[a], index[b]) for a, b in self.edges], dtype=np.int64)

    def keypoint_index(self, name: str) -> int:
        return self.keypoint_names.index(name)


class RobotRegistry(FrozenModel):
    """All robot types plus the shared material palette (RGB 0-255)."""

    schema_version: Literal[1] = 1
    materials: dict[str, RGB]
    robots: list[RobotType] = Field(min_length=1)

    @model_validator(mode="after")
    def _ids_names_materials(self) -> RobotRegistry:
        ids = sorted(r.class_id for r in self.robots)
        if ids != list(range(len(ids))):
            raise ValueError(f"class ids must be 0..{len(ids) - 1} without gaps, got {ids}")
        names = [r.name for r in self.robots]
        if len(set(names)) != len(names):
            raise ValueError("duplicate robot names")
        for robot in self.robots:
            for primitive in robot.primitives:
                if primitive.material not in self.materials:
                    raise ValueError(
                        f"{robot.name}.{primitive.name}: unknown material {primitive.material!r}"
                    )
        return self

    @cached_property
    def _by_name(self) -> dict[str, RobotType]:
        return {r.name: r for r in self.robots}

    @cached_property
    def _by_class_id(self) -> dict[int, RobotType]:
        return {r.class_id: r for r in self.robots}

    def by_name(self, name: str) -> RobotType:
        try:
            return self._by_name[name]
        except KeyError:
            raise KeyError(f"unknown robot type {name!r}; known: {sorted(self._by_name)}") from None

    def by_class_id(self, class_id: int) -> RobotType:
        try:
            return self._by_class_id[int(class_id)]
        except KeyError:
            raise KeyError(
                f"unknown robot class id {class_id}; known: {sorted(self._by_class_id)}"
            ) from None

    @property
    def class_names(self) -> list[str]:
        """Robot type names indexed by class id."""
        return [self._by_class_id[i].name for i in range(len(self.robots))]

    def material_rgb(self, material: str) -> np.ndarray:
        """Material colour as (3,) float64 RGB in 0..255."""
        return np.asarray(self.materials[material], dtype=np.float64)

    @property
    def robot_types(self) -> list[RobotType]:
        """Robot types ordered by class id."""
        return [self._by_class_id[i] for i in range(len(self.robots))]

    def __len__(self) -> int:
        return len(self.robots)


def load_registry(path: str | Path | None = None) -> RobotRegistry:
    """Read and validate a registry file; `None` reads the packaged robots.yaml."""
    source = Path(path) if path is not None else DEFAULT_REGISTRY_PATH
    with source.open("r", encoding="utf-8") as handle:
        data = yaml.safe_load(handle)
    return RobotRegistry.model_validate(data)
