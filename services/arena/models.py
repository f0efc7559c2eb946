"""Per-robot-type data the renderer and the ground truth share, computed once per registry."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from fleetsight.arena.ordering import (
    SeparatingPlanes,
    all_pairs,
    find_separating_planes,
    pad_convex_sets,
)
from fleetsight.robots.mesh import build_robot_mesh
from fleetsight.robots.registry import RobotRegistry, RobotType


@dataclass(frozen=True)
class RobotModel:
    """A robot type flattened for rendering: all arrays in the robot frame, metres."""

    robot: RobotType
    vertices: np.ndarray  # (V, 3) every part's vertices, concatenated
    face_vertices: tuple[np.ndarray, ...]  # per face, indices into `vertices`
    face_vertex_table: np.ndarray  # (F, Kmax) the same, padded by repeating an index
    face_normals: np.ndarray  # (F, 3) outward
    face_points: np.ndarray  # (F, 3) one vertex of each face
    face_rgb: np.ndarray  # (F, 3) 0..255
    part_faces: tuple[np.ndarray, ...]  # per part, indices into the face arrays
    part_centres: np.ndarray  # (P, 3)
    separating: SeparatingPlanes  # between parts, for the drawing order
    part_normals: np.ndarray  # (P, Fmax, 3) padded planes for ray tests
    part_offsets: np.ndarray  # (P, Fmax)
    keypoints: np.ndarray  # (22, 3)
    bounds: np.ndarray  # (2, 3) min and max corner
    footprint: np.ndarray  # (K, 3) convex hull of the mesh's top view, on the floor (z = 0)

    @property
    def name(self) -> str:
        return self.robot.name

    @property
    def class_id(self) -> int:
        return self.robot.class_id

    @property
    def bounding_centre(self) -> np.ndarray:
        centre: np.ndarray = self.bounds.mean(axis=0)
        return centre

    @property
    def bounding_radius(self) -> float:
        return float(np.linalg.norm(self.bounds[1] - self.bounds[0]) / 2.0)

    def box_corners(self) -> np.ndarray:
        """The 8 corners of the robot-frame bounding box, (8, 3)."""
        lo, hi = self.bounds
        return np.array(
            [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
        )


def _footprint(vertices: np.ndarray) -> np.ndarray:
    """Convex hull of the mesh seen from above, as floor points (K, 3): the outline of its contact
    shadow."""
    hull = cv2.convexHull(vertices[:, :2].astype(np.float32)).reshape(-1, 2).astype(np.float64)
    return np.column_stack([hull, np.zeros(len(hull))])


def build_robot_model(robot: RobotType, registry: RobotRegistry) -> RobotModel:
    mesh = build_robot_mesh(robot, registry)
    vertices: list[np.ndarray] = []
    faces: list[np.ndarray] = []
    normals: list[np.ndarray] = []
    points: list[np.ndarray] = []
    rgb: list[np.ndarray] = []
    part_faces: list[np.ndarray] = []
    base = 0
    for part in mesh.parts:
        first_face = len(faces)
        for face, normal in zip(part.faces, part.normals, strict=True):
            faces.append(face + base)
            normals.append(normal)
            points.append(part.vertices[face[0]])
            rgb.append(part.rgb[::-1])  # registry RGB -> OpenCV BGR
        part_faces.append(np.arange(first_face, len(faces)))
        vertices.append(part.vertices)
        base += len(part.vertices)
    padded_vertices, padded_normals, padded_offsets = pad_convex_sets(
        [p.vertices for p in mesh.parts],
        [p.normals for p in mesh.parts],
        [p.offsets for p in mesh.parts],
    )
    separating = find_separating_planes(
        padded_vertices, padded_normals, padded_offsets, *all_pairs(len(mesh.parts))
    )
    bounds = mesh.bounds
    widest = max(len(f) for f in faces)
    table = np.array([np.concatenate([f, np.repeat(f[:1], widest - len(f))]) for f in faces])
    return RobotModel(
        robot,
        np.concatenate(vertices),
        tuple(faces),
        table,
        np.array(normals),
        np.array(points),
        np.array(rgb),
        tuple(part_faces),
        np.array([p.vertices.mean(axis=0) for p in mesh.parts]),
        separating,
        padded_normals,
        padded_offsets,
        robot.keypoints_xyz(),
        bounds,
        _footprint(np.concatenate(vertices)),
    )


def build_robot_models(registry: RobotRegistry) -> dict[str, RobotModel]:
    """Models for every robot type, by name."""
    return {robot.name: build_robot_model(robot, registry) for robot in registry.robot_types}
