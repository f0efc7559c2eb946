"""Exact drawing order for disjoint convex parts (painter's algorithm without per-pixel depth).

Two disjoint convex polyhedra have a separating plane; for our meshes one of their face planes
always works. If the camera is on part B's side of that plane, B may hide A but A can never
hide B, so A is drawn first. Those pairwise constraints, sorted topologically (far-to-near as
the tie-break), give an order with no occlusion mistakes; within one convex part the
front-facing faces never overlap, so their order is free.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_TOUCH_TOLERANCE = 1e-6  # metres: parts that share a face still count as separated


@dataclass(frozen=True)
class SeparatingPlanes:
    """For pairs (first[k], second[k]): a plane normals[k] @ x = offsets[k] with `second` on its
    positive side."""

    first: np.ndarray  # (P,) int64
    second: np.ndarray  # (P,) int64
    normals: np.ndarray  # (P, 3)
    offsets: np.ndarray  # (P,)


def pad_convex_sets(
    vertex_sets: list[np.ndarray], normal_sets: list[np.ndarray], offset_sets: list[np.ndarray]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stack ragged parts: vertices (M, V, 3) padded by repeating a vertex, planes (M, F, 3)/(M, F)
    padded by repeating a plane (neither changes the polyhedron)."""
    most_vertices = max(len(v) for v in vertex_sets)
    most_faces = max(len(n) for n in normal_sets)
    vertices = np.stack(
        [np.concatenate([v, np.repeat(v[:1], most_vertices - len(v), 0)]) for v in vertex_sets]
    )
    normals = np.stack(
        [np.concatenate([n, np.repeat(n[:1], most_faces - len(n), 0)]) for n in normal_sets]
    )
    offsets = np.stack(
        [np.concatenate([o, np.repeat(o[:1], most_faces - len(o))]) for o in offset_sets]
    )
    return vertices, normals, offsets


def find_separating_planes(
    vertices: np.ndarray,
    normals: np.ndarray,
    offsets: np.ndarray,
    first: np.ndarray,
    second: np.ndarray,
) -> SeparatingPlanes:
    """Separating face planes for the given pairs of padded convex sets; pairs without one are
    dropped.

    vertices (M, V, 3), normals (M, F, 3), offsets (M, F); first/second (P,) indices into M.
    """
    # Faces of `first` with every vertex of `second` outside (or on) them.
    of_first = (
        np.einsum("pfj,pvj->pfv", normals[first], vertices[second]) - offsets[first][..., None]
    )
    ok_first = (of_first >= -_TOUCH_TOLERANCE).all(axis=2)  # (P, F)
    of_second = (
        np.einsum("pfj,pvj->pfv", normals[second], vertices[first]) - offsets[second][..., None]
    )
    ok_second = (of_second >= -_TOUCH_TOLERANCE).all(axis=2)
    use_first = ok_first.any(axis=1)
    use_second = ~use_first & ok_second.any(axis=1)
    pick_first, pick_second = ok_first.argmax(axis=1), ok_second.argmax(axis=1)
    plane_normals = np.where(
        use_first[:, None], normals[first, pick_first], -normals[second, pick_second]
    )
    plane_offsets = np.where(use_first, offsets[first, pick_first], -offsets[second, pick_second])
    keep = use_first | use_second
    return SeparatingPlanes(first[keep], second[keep], plane_normals[keep], plane_offsets[keep])


def all_pairs(count: int) -> tuple[np.ndarray, np.ndarray]:
    first, second = np.triu_indices(count, k=1)
    return first.astype(np.int64), second.astype(np.int64)


def drawing_order(
    planes: SeparatingPlanes, count: int, eye: np.ndarray, distances: np.ndarray
) -> list[int]:
    """Indices 0..count-1 in back-to-front order for a camera at `eye` (same frame as the planes).

    distances (count,) break ties (farther first) and any cycle the constraints might contain.
    """
    side = planes.normals @ eye - planes.offsets
    behind = np.where(side > 0, planes.first, planes.second)  # drawn first
    front = np.where(side > 0, planes.second, planes.first)
    must_precede = np.zeros((count, count), dtype=bool)
    must_precede[behind, front] = True
    waiting = must_precede.sum(axis=0)
    remaining = np.ones(count, dtype=bool)
    order: list[int] = []
    for _ in range(count):
        ready = remaining & (waiting == 0)
        pool = ready if ready.any() else remaining  # a cycle: fall back to distance
        candidate = int(np.argmax(np.where(pool, distances, -np.inf)))
        order.append(candidate)
        remaining[candidate] = False
        waiting = waiting - must_precede[candidate]
    return order
