"""Step 4 of PnP-FT: PnP on the kept keypoints, LM-refined, ranked by our own reprojection error.

Also step 2's initial solve, the prior G is measured against when no track gives one: every
keypoint the detector is confident about, inside RANSAC (`initial_solve_ransac`) so that an
outlier cannot bend the prior it is then judged by.
"""

from __future__ import annotations

import numpy as np

from ..errors import NoPose, SolverFailed
from ..settings import PnPFTSettings
from ..solvers import CameraPose, PnPProblem, RansacSolver, Solver, make_solver, refine_lm
from ..solvers.base import reprojection_rmse


class PoseSolvers:
    """The settings' solver twice: as the final solve, and (in RANSAC) as the initial one."""

    def __init__(self, settings: PnPFTSettings, seed: int) -> None:
        self.settings = settings
        self._final = self._in_ransac(seed) if settings.ransac else make_solver(settings.solver)
        self._initial: Solver = self._in_ransac(seed + 1)

    def _in_ransac(self, seed: int) -> RansacSolver:
        return RansacSolver(
            make_solver(self.settings.solver),
            self.settings.ransac_threshold_px,
            self.settings.ransac_iterations,
            seed,
        )

    def initial(self, problem: PnPProblem, response: np.ndarray) -> CameraPose:
        """A first pose from every keypoint with S >= initial_confidence (no track prior)."""
        confident = response >= self.settings.initial_confidence
        needed = self.settings.minimum_keypoints_for_solver
        if confident.sum() < needed:
            raise NoPose(
                "few_keypoints", f"{int(confident.sum())} confident keypoints, {needed} needed"
            )
        subset = problem.subset(confident)
        solver = (
            self._initial
            if self.settings.initial_solve_ransac
            else make_solver(self.settings.solver)
        )
        try:
            return min(
                (refine_lm(c, subset) for c in solver.solve(subset)),
                key=lambda c: reprojection_rmse(c, subset),
            )
        except SolverFailed as failure:
            raise NoPose("no_solution", f"initial solve failed: {failure}") from failure

    def final(self, problem: PnPProblem, prior_pose: CameraPose) -> CameraPose:
        """The best candidate by our own reprojection error, LM-refined when `refine_lm`."""
        try:
            candidates = self._final.solve(problem, prior_pose)
        except SolverFailed as failure:
            raise NoPose("no_solution", str(failure)) from failure
        if self.settings.refine_lm:
            candidates = [refine_lm(c, problem) for c in candidates]
        best = min(candidates, key=lambda c: reprojection_rmse(c, problem))
        if not np.isfinite(reprojection_rmse(best, problem)):
            raise NoPose("no_solution", "every solution puts keypoints behind the camera")
        return best
