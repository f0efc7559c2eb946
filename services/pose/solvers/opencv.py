"""OpenCV's PnP solvers (SQPNP, ITERATIVE, EPNP, IPPE) and its Levenberg-Marquardt refinement.

Every OpenCV error is translated here into SolverFailed. OpenCV's own success flag and error
report are not trusted: callers rank candidates by `reprojection_rmse`, which we compute.
"""

from __future__ import annotations

import cv2
import numpy as np

from ..errors import SolverFailed
from .base import CameraPose, PnPProblem, is_planar, reprojection_rmse

_FLAGS = {
    "sqpnp": cv2.SOLVEPNP_SQPNP,
    "iterative": cv2.SOLVEPNP_ITERATIVE,
    "epnp": cv2.SOLVEPNP_EPNP,
    "ippe": cv2.SOLVEPNP_IPPE,
}
# ITERATIVE without a guess starts from OpenCV's own DLT, which needs 6 non-planar points.
_ITERATIVE_UNSEEDED_MINIMUM = 6
_LM_CRITERIA = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 1e-10)


class OpenCvSolver:
    """One of OpenCV's methods via solvePnPGeneric (which returns every solution it finds)."""

    minimum_points = 4

    def __init__(self, name: str) -> None:
        if name not in _FLAGS:
            raise ValueError(f"unknown OpenCV solver {name!r}; known: {sorted(_FLAGS)}")
        self.name = name
        self._flag = _FLAGS[name]

    def solve(self, problem: PnPProblem, prior: CameraPose | None = None) -> list[CameraPose]:
        """Candidates best first; ITERATIVE starts from `prior` when one is given."""
        if len(problem) < self.minimum_points:
            raise SolverFailed(
                f"{self.name} needs >= {self.minimum_points} points, got {len(problem)}"
            )
        if self.name == "ippe" and not is_planar(problem.object_points, 1e-2):
            raise SolverFailed("IPPE needs coplanar object points")
        if (
            self.name == "iterative"
            and prior is None
            and len(problem) < _ITERATIVE_UNSEEDED_MINIMUM
        ):
            prior = OpenCvSolver("epnp").solve(problem)[0]
        if self.name == "ippe":
            return self._ippe_in_plane_frame(problem)
        return self._generic(problem, prior)

    def _ippe_in_plane_frame(self, problem: PnPProblem) -> list[CameraPose]:
        """IPPE on points moved to their own plane's z = 0, mapped back to the robot frame.

        OpenCV 5.0's IPPE returned wrong poses (91 px RMSE on exact data) for a plane at z = 0.098
        in the object frame, and exact ones once the same plane was moved to z = 0; it also failed
        (72 px) for one of the plane's two normal directions. So both directions are tried and the
        candidates ranked by our own reprojection error.
        """
        centre = problem.object_points.mean(axis=0)
        _, _, vt = np.linalg.svd(problem.object_points - centre)
        axes = vt if np.linalg.det(vt) > 0 else vt * np.array([[1.0], [1.0], [-1.0]])
        candidates = []
        for plane_axes in (axes, axes * np.array([[1.0], [-1.0], [-1.0]])):
            in_plane = (problem.object_points - centre) @ plane_axes.T
            in_plane[:, 2] = 0.0
            flat = PnPProblem(
                in_plane, problem.image_points, problem.camera_matrix, problem.distortion
            )
            # x_plane = A (x_robot - c)  =>  R_cam_robot = R_cam_plane A,
            # t = t_cam_plane - R_cam_plane A c.
            candidates += [
                CameraPose(
                    pose.rotation @ plane_axes,
                    pose.translation - pose.rotation @ plane_axes @ centre,
                )
                for pose in self._generic(flat, None)
            ]
        return sorted(candidates, key=lambda c: reprojection_rmse(c, problem))

    def _generic(self, problem: PnPProblem, prior: CameraPose | None) -> list[CameraPose]:
        seeded = prior if self.name == "iterative" else None
        rvec = seeded.rvec.reshape(3, 1).copy() if seeded is not None else None
        tvec = seeded.translation.reshape(3, 1).copy() if seeded is not None else None
        try:
            count, rvecs, tvecs, _ = cv2.solvePnPGeneric(
                np.ascontiguousarray(problem.object_points, dtype=np.float64).reshape(-1, 1, 3),
                np.ascontiguousarray(problem.image_points, dtype=np.float64).reshape(-1, 1, 2),
                problem.camera_matrix,
                problem.distortion,
                flags=self._flag,
                useExtrinsicGuess=seeded is not None,
                rvec=rvec,
                tvec=tvec,
            )
        except cv2.error as error:
            raise SolverFailed(f"OpenCV {self.name} failed: {error}") from error
        candidates = [
            CameraPose.from_rvec(r, t) for r, t in zip(rvecs[:count], tvecs[:count], strict=True)
        ]
        candidates = [c for c in candidates if c.is_finite()]
        if not candidates:
            raise SolverFailed(f"OpenCV {self.name} returned no solution")
        return candidates


def refine_lm(pose: CameraPose, problem: PnPProblem) -> CameraPose:
    """`pose` polished by cv2.solvePnPRefineLM on all of the problem's points (>= 4 needed)."""
    rvec = pose.rvec.reshape(3, 1).copy()
    tvec = pose.translation.reshape(3, 1).copy()
    try:
        rvec, tvec = cv2.solvePnPRefineLM(
            np.ascontiguousarray(problem.object_points, dtype=np.float64).reshape(-1, 1, 3),
            np.ascontiguousarray(problem.image_points, dtype=np.float64).reshape(-1, 1, 2),
            problem.camera_matrix,
            problem.distortion,
            rvec,
            tvec,
            _LM_CRITERIA,
        )
    except cv2.error as error:
        raise SolverFailed(f"OpenCV LM refinement failed: {error}") from error
    refined = CameraPose.from_rvec(rvec, tvec)
    return refined if refined.is_finite() else pose
