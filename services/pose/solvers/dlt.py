"""The seed's DLT: a 3x4 projection from >= 6 non-coplanar correspondences, then [R | t] from it.

Steps (the seed's equations 8-11): normalise the 2D and 3D points (Hartley: zero mean, mean
distance sqrt(2) and sqrt(3)); solve A m = 0 by SVD for M; since the image points were undistorted
and divided by K first, M is already K^-1 M; R is the orthonormalisation U V^T of M's left 3x3
block (sign of M chosen so det R = +1), and t is M's fourth column divided by the same scale
(the mean singular value of the left block).
"""

from __future__ import annotations

import numpy as np

from ..errors import SolverFailed
from .base import CameraPose, PnPProblem, is_planar

NAME = "dlt"


class DltSolver:
    name = NAME
    minimum_points = 6

    def solve(self, problem: PnPProblem, prior: CameraPose | None = None) -> list[CameraPose]:
        """One candidate; `prior` is unused (DLT is closed-form)."""
        if len(problem) < self.minimum_points:
            raise SolverFailed(f"DLT needs >= {self.minimum_points} points, got {len(problem)}")
        if is_planar(problem.object_points):
            raise SolverFailed("DLT needs non-coplanar object points")
        normalized = problem.normalized_image_points()
        image_scaling, image_normalized = _hartley(normalized)
        object_scaling, object_normalized = _hartley(problem.object_points)
        projection = _projection_matrix(image_normalized, object_normalized)
        projection = np.linalg.inv(image_scaling) @ projection @ object_scaling
        return [_rigid_from_projection(projection)]


def _hartley(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Similarity T ((D+1, D+1)) moving (N, D) points to zero mean, mean distance sqrt(D); and
    T·points."""
    dimension = points.shape[1]
    centre = points.mean(axis=0)
    mean_distance = float(np.mean(np.linalg.norm(points - centre, axis=1)))
    if mean_distance < 1e-12:
        raise SolverFailed("all points coincide")
    scale = np.sqrt(dimension) / mean_distance
    scaling = np.eye(dimension + 1)
    scaling[:dimension, :dimension] *= scale
    scaling[:dimension, dimension] = -scale * centre
    return scaling, (points - centre) * scale


def _projection_matrix(image: np.ndarray, world: np.ndarray) -> np.ndarray:
    """(3, 4) M with image ~ M [world; 1], from (N, 2) and (N, 3) normalised points."""
    count = len(image)
    homogeneous = np.column_stack([world, np.ones(count)])
    design = np.zeros((2 * count, 12))
    design[0::2, 0:4] = homogeneous
    design[0::2, 8:12] = -image[:, :1] * homogeneous
    design[1::2, 4:8] = homogeneous
    design[1::2, 8:12] = -image[:, 1:2] * homogeneous
    _, singular_values, vt = np.linalg.svd(design)
    if singular_values[-2] < 1e-10 * singular_values[0]:
        raise SolverFailed("DLT system is rank-deficient (degenerate point configuration)")
    projection: np.ndarray = vt[-1].reshape(3, 4)
    return projection


def _rigid_from_projection(projection: np.ndarray) -> CameraPose:
    """[R | t] from M ~ lambda [R | t]: SVD orthonormalisation with the sign fixed so det R = +1."""
    left = projection[:, :3]
    if np.linalg.det(left) < 0:
        projection = -projection
        left = -left
    u, singular_values, vt = np.linalg.svd(left)
    rotation = u @ vt
    scale = float(np.mean(singular_values))
    if scale < 1e-12:
        raise SolverFailed("DLT projection has a zero rotation block")
    return CameraPose(rotation, projection[:, 3] / scale)
