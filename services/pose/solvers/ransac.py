"""RANSAC around any solver: minimal samples, inliers by reprojection distance, refit on inliers.

The fit on every point is tried first: where it explains every point within the threshold, that
is the largest consensus there is, and RANSAC's answer (the refit on its inliers) is that very fit,
so no sample is drawn; otherwise its inliers seed the consensus, which lets the classic bound on
the number of samples stop as soon as it would have with that consensus found by a sample.

A caller may hand `solve` its own hypotheses instead of random samples (PnP-FT's upright robot
on the floor from every pair of keypoints, floor_solve.py, under the ground-plane prior): all of
them are scored at once (`project_many`), which costs less than one minimal solve in ten.
"""

from __future__ import annotations

import numpy as np

from ..errors import SolverFailed
from .base import CameraPose, PnPProblem, Solver, project_many, reprojection_residuals

# (H, 3, 3) rotations and (H, 3) translations (metres) of camera-frame pose hypotheses.
Hypotheses = tuple[np.ndarray, np.ndarray]


class RansacSolver:
    """Wraps `inner`; `last_inliers` holds the (N,) bool inlier mask of the latest solve.

    threshold_px and iterations have no defaults here: PnP-FT passes its settings'
    (`ransac_threshold_px`, `ransac_iterations`)."""

    def __init__(
        self,
        inner: Solver,
        threshold_px: float,
        iterations: int,
        seed: int = 0,
        confidence: float = 0.99,
    ) -> None:
        if threshold_px <= 0 or iterations < 1 or not 0 < confidence < 1:
            raise ValueError(
                "RANSAC needs threshold_px > 0, iterations >= 1 and 0 < confidence < 1"
            )
        self.confidence = confidence
        self.inner = inner
        self.name = f"ransac_{inner.name}"
        self.minimum_points = inner.minimum_points
        self.threshold_px = threshold_px
        self.iterations = iterations
        self._rng = np.random.default_rng(seed)
        self.last_inliers: np.ndarray | None = None

    def solve(
        self,
        problem: PnPProblem,
        prior: CameraPose | None = None,
        hypotheses: Hypotheses | None = None,
    ) -> list[CameraPose]:
        """The inner solver's candidates on the largest consensus found: among the fit on every
        point and random minimal samples, or the given `hypotheses` when there are any."""
        count = len(problem)
        if count < self.minimum_points:
            raise SolverFailed(f"{self.name} needs >= {self.minimum_points} points, got {count}")
        whole, best = self._whole_fit(problem, prior)
        if not best.all():
            best = (
                self._sampled_consensus(problem, prior, best)
                if hypotheses is None or not len(hypotheses[0])
                else self._hypotheses_consensus(problem, hypotheses, best)
            )
        if best.sum() < self.minimum_points:
            raise SolverFailed(f"{self.name}: no consensus of {self.minimum_points} inliers")
        self.last_inliers = best
        if best.all() and whole:  # the refit on every point is the fit on every point
            return whole
        return self.inner.solve(problem.subset(best), prior)

    def _whole_fit(
        self, problem: PnPProblem, prior: CameraPose | None
    ) -> tuple[list[CameraPose], np.ndarray]:
        """(the inner solver's candidates on every point, (N,) bool the inliers of the one that
        explains most); no candidates and no inliers where the inner solver fails."""
        try:
            candidates = self.inner.solve(problem, prior)
        except SolverFailed:
            return [], np.zeros(len(problem), dtype=bool)
        consensus = [self._inliers(candidate, problem) for candidate in candidates]
        return candidates, max(consensus, key=lambda inliers: int(inliers.sum()))

    def _hypotheses_consensus(
        self, problem: PnPProblem, hypotheses: Hypotheses, seed_inliers: np.ndarray
    ) -> np.ndarray:
        """(N,) bool: the largest inlier set among the (H,) hypotheses' (ties: the smaller sum of
        inlier distances), or `seed_inliers` where none explains more."""
        pixels, depth = project_many(*hypotheses, problem)
        distance = np.linalg.norm(pixels - problem.image_points, axis=2)  # (H, N) px
        agree = (distance < self.threshold_px) & np.all(depth > 0, axis=1)[:, None]
        residual = np.where(agree, distance, 0.0).sum(axis=1)
        best = np.lexsort((residual, -agree.sum(axis=1)))[0]
        inliers: np.ndarray = agree[best]
        return inliers if inliers.sum() > seed_inliers.sum() else seed_inliers

    def _sampled_consensus(
        self, problem: PnPProblem, prior: CameraPose | None, seed_inliers: np.ndarray
    ) -> np.ndarray:
        """(N,) bool: the largest inlier set any minimal sample's pose explains, or
        `seed_inliers` (N,) bool where none explains more."""
        count = len(problem)
        best = seed_inliers
        sample_size = min(count, self.minimum_points + 1)
        for iteration in range(self.iterations):
            if iteration >= self._iterations_needed(best.mean(), sample_size):
                break
            sample = self._rng.choice(count, size=sample_size, replace=False)
            try:
                candidates = self.inner.solve(problem.subset(sample), prior)
            except SolverFailed:
                continue
            for candidate in candidates:
                inliers = self._inliers(candidate, problem)
                if inliers.sum() > best.sum():
                    best = inliers
        return best

    def _iterations_needed(self, inlier_ratio: float, sample_size: int) -> float:
        """Samples after which an all-inlier one was drawn with `confidence` (the classic RANSAC
        bound)."""
        all_inliers = inlier_ratio**sample_size
        if all_inliers <= 0:
            return float("inf")
        if all_inliers >= 1:
            return 1.0
        return float(np.log(1 - self.confidence) / np.log(1 - all_inliers))

    def _inliers(self, pose: CameraPose, problem: PnPProblem) -> np.ndarray:
        depth = problem.object_points @ pose.rotation[2] + pose.translation[2]
        if np.any(depth <= 0):
            return np.zeros(len(problem), dtype=bool)
        distance = np.linalg.norm(reprojection_residuals(pose, problem), axis=1)
        inliers: np.ndarray = distance < self.threshold_px
        return inliers
