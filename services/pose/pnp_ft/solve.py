"""Step 4 of PnP-FT: PnP on the kept keypoints, LM-refined, ranked by our own reprojection error.

Also step 2's initial solve, the prior G is measured against when no track gives one: every
keypoint the detector is confident about, inside RANSAC (`initial_solve_ransac`) so that an
outlier cannot bend the prior it is then judged by.

Where the keypoints step 3 keeps are exactly the confident ones and the initial solve used them
all (no outlier found), the final solve would repeat it step for step (same points, same
deterministic solver and LM): its result is reused (`InitialFit`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import NoPose, SolverFailed
from ..floor_solve import upright_hypotheses
from ..settings import PnPFTSettings
from ..solvers import CameraPose, PnPProblem, RansacSolver, Solver, make_solver, refine_lm
from ..solvers.base import reprojection_rmse


@dataclass(frozen=True)
class InitialFit:
    """The initial solve's pose, and (K,) bool `solved_on`: the keypoints it was solved and
    LM-refined on when it used every confident one (None: RANSAC set some aside)."""

    pose: CameraPose
    solved_on: np.ndarray | None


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

    def initial(
        self,
        problem: PnPProblem,
        response: np.ndarray,
        world_from_camera: np.ndarray | None = None,
    ) -> CameraPose:
        """A first pose from every keypoint with S >= initial_confidence (no track prior);
        with (4, 4) `world_from_camera` and the ground prior on, RANSAC tries the robot level
        on the floor from every pair of them instead of random samples."""
        return self.initial_fit(problem, response, world_from_camera).pose

    def initial_fit(
        self,
        problem: PnPProblem,
        response: np.ndarray,
        world_from_camera: np.ndarray | None = None,
    ) -> InitialFit:
        """`initial`'s pose, with the keypoints it used when that was every confident one."""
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
            pose = min(
                (refine_lm(c, subset) for c in self._candidates(solver, subset, world_from_camera)),
                key=lambda c: reprojection_rmse(c, subset),
            )
        except SolverFailed as failure:
            raise NoPose("no_solution", f"initial solve failed: {failure}") from failure
        inliers = solver.last_inliers if isinstance(solver, RansacSolver) else None
        whole = inliers is None or bool(inliers.all())
        return InitialFit(pose, confident if whole else None)

    def _candidates(
        self, solver: Solver, problem: PnPProblem, world_from_camera: np.ndarray | None
    ) -> list[CameraPose]:
        if not isinstance(solver, RansacSolver):
            return solver.solve(problem)
        hypotheses = None
        if world_from_camera is not None and self.settings.ground_plane.enabled:
            hypotheses = upright_hypotheses(problem, world_from_camera)
        return solver.solve(problem, None, hypotheses)

    def final(
        self,
        problem: PnPProblem,
        prior_pose: CameraPose,
        kept: np.ndarray | None = None,
        initial: InitialFit | None = None,
    ) -> CameraPose:
        """The best candidate by our own reprojection error, LM-refined when `refine_lm`;
        `initial`'s pose where it was solved exactly so on the (K,) bool `kept` keypoints."""
        if initial is not None and self._repeats(kept, initial.solved_on):
            return self._finite(initial.pose, problem)
        try:
            candidates = self._final.solve(problem, prior_pose)
        except SolverFailed as failure:
            raise NoPose("no_solution", str(failure)) from failure
        if self.settings.refine_lm:
            candidates = [refine_lm(c, problem) for c in candidates]
        errors = [reprojection_rmse(c, problem) for c in candidates]
        best = int(np.argmin(errors))
        if not np.isfinite(errors[best]):
            raise NoPose("no_solution", "every solution puts keypoints behind the camera")
        return candidates[best]

    def _repeats(self, kept: np.ndarray | None, solved_on: np.ndarray | None) -> bool:
        """Would the final solve on (K,) bool `kept` repeat an initial one solved on (K,) bool
        `solved_on` step for step?"""
        return (
            kept is not None
            and solved_on is not None
            and self.settings.refine_lm
            and not self.settings.ransac
            and self.settings.solver != "iterative"  # the only solver a prior pose seeds
            and np.array_equal(kept, solved_on)
        )

    @staticmethod
    def _finite(best: CameraPose, problem: PnPProblem) -> CameraPose:
        if not np.isfinite(reprojection_rmse(best, problem)):
            raise NoPose("no_solution", "every solution puts keypoints behind the camera")
        return best
