"""Robot primitives as convex polyhedra (vertices, faces, outward planes) in the robot frame.

The renderer draws these faces and the ground-truth ray tests clip against their planes, so
what is drawn and what counts as occluding are the same geometry.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fleetsight.robots.registry import BoxPrimitive, CylinderPrimitive, RobotRegistry, RobotType


@dataclass(frozen=True)
class ConvexPart:
    """One primitive as a convex polyhedron; the inside is where normals @ x <= offsets."""

    name: str
    vertices: np.ndarray  # (V, 3) float64, metres, robot frame
    faces: tuple[np.ndarray, ...]  # each (k,) int64 indices into `vertices`, ordered round the face
    normals: np.ndarray  # (F, 3) outward unit normals
    offsets: np.ndarray  # (F,) plane offsets: normals[f] @ x == offsets[f] on face f
    rgb: np.ndarray  # (3,) float64, 0..255


@dataclass(frozen=True)
class RobotMesh:
    robot: RobotType
    parts: tuple[ConvexPart, ...]

    @property
    def bounds(self) -> np.ndarray:
        """Axis-aligned bounds of the mesh in the robot frame, (2, 3): min row, max row."""
        every = np.concatenate([p.vertices for p in self.parts])
        return np.stack([every.min(axis=0), every.max(axis=0)])


def rotation_from_rpy_deg(rpy_deg: tuple[float, float, float]) -> np.ndarray:
    """Rz(yaw) @ Ry(pitch) @ Rx(roll), (3, 3)."""
    roll, pitch, yaw = np.deg2rad(rpy_deg)
    cr, sr, cp, sp, cy, sy = (
        np.cos(roll),
        np.sin(roll),
        np.cos(pitch),
        np.sin(pitch),
        np.cos(yaw),
        np.sin(yaw),
    )
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    rotation: np.ndarray = rz @ ry @ rx
    return rotation


# Columns: where the cylinder's local x, y, z (z = its axis) go. Local x maps to robot z for
# horizontal cylinders so that a face of the prism sits flat on top (wheel tops, see registry).
_AXIS_FRAMES = {
    "z": np.eye(3),
    "x": np.array([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]]).T,
    "y": np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]).T,
}


def _box_local(size: tuple[float, float, float]) -> tuple[np.ndarray, list[list[int]]]:
    half = np.asarray(size) / 2.0
    signs = np.array(
        [[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float64
    )
    faces = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]
    return signs * half, faces


def _cylinder_local(
    radius: float, length: float, segments: int
) -> tuple[np.ndarray, list[list[int]]]:
    # Vertices half a step off the face centres and pushed out so each face touches the cylinder.
    angles = (np.arange(segments) + 0.5) * 2.0 * np.pi / segments
    ring = np.stack([np.cos(angles), np.sin(angles)], axis=1) * radius / np.cos(np.pi / segments)
    bottom = np.column_stack([ring, np.full(segments, -length / 2.0)])
    top = np.column_stack([ring, np.full(segments, length / 2.0)])
    sides = [
        [k, (k + 1) % segments, segments + (k + 1) % segments, segments + k]
        for k in range(segments)
    ]
    caps = [list(range(segments)), list(range(segments, 2 * segments))]
    return np.concatenate([bottom, top]), sides + caps


def _face_planes(vertices: np.ndarray, faces: list[list[int]]) -> tuple[np.ndarray, np.ndarray]:
    centre = vertices.mean(axis=0)
    normals = []
    for face in faces:
        a, b, c = vertices[face[0]], vertices[face[1]], vertices[face[2]]
        normal = np.cross(b - a, c - a)
        normal /= np.linalg.norm(normal)
        if normal @ (vertices[face].mean(axis=0) - centre) < 0:
            normal = -normal
        normals.append(normal)
    normals_arr = np.array(normals)
    offsets = np.einsum("fj,fj->f", normals_arr, np.array([vertices[f[0]] for f in faces]))
    return normals_arr, offsets


def primitive_to_part(primitive: BoxPrimitive | CylinderPrimitive, rgb: np.ndarray) -> ConvexPart:
    if isinstance(primitive, BoxPrimitive):
        local, faces = _box_local(primitive.size)
        rotation = rotation_from_rpy_deg(primitive.rpy_deg)
    else:
        local, faces = _cylinder_local(primitive.radius, primitive.length, primitive.segments)
        rotation = rotation_from_rpy_deg(primitive.rpy_deg) @ _AXIS_FRAMES[primitive.axis]
    vertices = local @ rotation.T + np.asarray(primitive.xyz)
    normals, offsets = _face_planes(vertices, faces)
    return ConvexPart(
        primitive.name,
        vertices,
        tuple(np.asarray(f, dtype=np.int64) for f in faces),
        normals,
        offsets,
        np.asarray(rgb, dtype=np.float64),
    )


def build_robot_mesh(robot: RobotType, registry: RobotRegistry) -> RobotMesh:
    parts = tuple(primitive_to_part(p, registry.material_rgb(p.material)) for p in robot.primitives)
    return RobotMesh(robot, parts)


def distance_to_surface(part: ConvexPart, points: np.ndarray) -> np.ndarray:
    """Unsigned distance (metres) from points (N, 3) to the part's surface, (N,).

    Exact inside the part; outside it is the largest plane distance, a lower bound that is exact
    near faces, which is all the keypoint-on-surface check needs.
    """
    signed: np.ndarray = points @ part.normals.T - part.offsets  # (N, F)
    distance: np.ndarray = np.abs(signed.max(axis=1))
    return distance
