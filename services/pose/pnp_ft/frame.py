"""PnP-FT for every robot of one camera frame at once (`PnPFT.estimate_frame`).

Steps 1-4 (keypoints, consistency, the PnP solve: OpenCV, tens of microseconds a robot) run per
robot; the ambiguity test's prior verdict, the prior refinement (batched_refinement.py), the
residual check and the covariance run for all robots in one set of array calls; the uprightness
re-solves and the floor solve (rare) per robot. Each robot goes through the steps `estimate`
takes for it, so the results are its results to round-off (tests/unit/pose/test_batched_frame.py);
what is saved is numpy's per-call cost, paid once a frame instead of once a robot.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from fleetsight.common.calibration import CameraCalibration
from fleetsight.proto.messages import Detection, Pose, PoseFailure, Transform

from ..covariance import world_pose_covariances
from ..errors import NoPose
from ..jacobian import UndistortedProblem
from ..solvers import CameraPose, PnPProblem
from .ambiguity import resolve_ambiguities
from .keypoints import DetectedKeypoints, require_calibration
from .report import SolvedPose, as_pose, checked_residuals

if TYPE_CHECKING:
    from .estimator import PnPFT


@dataclass(frozen=True)
class Unrefined:
    """A detection's PnP solve before the ambiguity test and the prior refinement."""

    keypoints: DetectedKeypoints
    detection: Detection
    kept: PnPProblem
    camera_pose: CameraPose
    ambiguous: bool


class FrameSolve:
    """One frame through one PnPFT (its settings, tables and counters)."""

    def __init__(self, estimator: PnPFT) -> None:
        self.estimator = estimator

    def estimate(
        self,
        detections: Sequence[Detection],
        calibration: CameraCalibration | None,
        priors: list[Transform | np.ndarray | None],
    ) -> list[Pose | PoseFailure]:
        """Per detection, in order, its Pose or PoseFailure (detection_index = position)."""
        outcomes = [
            self._unrefined_or_final(detection, calibration, prior)
            for detection, prior in zip(detections, priors, strict=True)
        ]
        pending = [i for i, outcome in enumerate(outcomes) if isinstance(outcome, Unrefined)]
        unrefined = [outcome for outcome in outcomes if isinstance(outcome, Unrefined)]
        if unrefined:
            assert calibration is not None  # an Unrefined outcome had one
            finished = self._finish(unrefined, calibration)
            for index, solved in zip(pending, finished, strict=True):
                outcomes[index] = solved
        results: list[Pose | PoseFailure] = []
        for index, (outcome, detection, prior) in enumerate(
            zip(outcomes, detections, priors, strict=True)
        ):
            if isinstance(outcome, NoPose):
                self.estimator.failures[outcome.reason] += 1
                results.append(PoseFailure(detection_index=index, reason=str(outcome)))
                continue
            assert isinstance(outcome, SolvedPose)
            results.append(
                as_pose(
                    self.estimator._checked_against(outcome, prior),
                    detection,
                    index,
                    self.estimator.settings,
                )
            )
        return results

    def _unrefined_or_final(
        self,
        detection: Detection,
        calibration: CameraCalibration | None,
        prior: Transform | np.ndarray | None,
    ) -> Unrefined | SolvedPose | NoPose:
        """Steps 1-4 (the PnP solve before the ambiguity test and the prior refinement), or
        where they fail the floor solve's result (or why there is none)."""
        try:
            calibration = require_calibration(calibration)
            keypoints = self.estimator._read(detection, calibration)
        except NoPose as no_pose:
            return no_pose
        try:
            kept, camera_pose = self.estimator._solved(keypoints, detection, calibration, prior)
        except NoPose as no_pose:
            return self.estimator._rescued_or_failure(keypoints, calibration, no_pose)
        return Unrefined(keypoints, detection, kept, camera_pose, False)

    def _finish(
        self, frame: list[Unrefined], calibration: CameraCalibration
    ) -> list[SolvedPose | NoPose]:
        """The prior refinement of the frame's unrefined poses at once; per robot the
        uprightness check; the residual checks and covariances at once (the floor solve where
        a check fails)."""
        resolved = resolve_ambiguities(
            [item.camera_pose for item in frame],
            [item.kept for item in frame],
            self.estimator.settings,
            self.estimator._world_up_in_camera(calibration),
        )
        frame = [
            replace(item, camera_pose=pose, ambiguous=ambiguous)
            for item, (pose, ambiguous) in zip(frame, resolved, strict=True)
        ]
        camera_in_world = self.estimator._camera_in_world(calibration)
        problems = [UndistortedProblem.of(item.kept) for item in frame]
        starts = np.stack([camera_in_world @ item.camera_pose.matrix for item in frame])
        refined = self.estimator._batched.refine(starts, camera_in_world, problems)
        outcomes: list[SolvedPose | NoPose | None] = []  # None: upright, checked below
        upright: list[tuple[int, PnPProblem, np.ndarray]] = []
        for index, (item, world_from_robot) in enumerate(zip(frame, refined, strict=True)):
            try:
                upright.append((index, *self._stood_upright(item, calibration, world_from_robot)))
                outcomes.append(None)
            except NoPose as no_pose:
                outcomes.append(
                    self.estimator._rescued_or_failure(item.keypoints, calibration, no_pose)
                )
        if upright:
            self._check_and_cover(frame, calibration, upright, outcomes)
        return [outcome for outcome in outcomes if outcome is not None]

    def _check_and_cover(
        self,
        frame: list[Unrefined],
        calibration: CameraCalibration,
        upright: list[tuple[int, PnPProblem, np.ndarray]],
        outcomes: list[SolvedPose | NoPose | None],
    ) -> None:
        """Step 6 for the frame's upright poses at once: the residual check (the floor solve
        where it refuses) and the covariance; fills their places in `outcomes`."""
        posed = [index for index, _, _ in upright]
        kept = [problem for _, problem, _ in upright]
        world = np.stack([pose for _, _, pose in upright])
        camera_in_world = self.estimator._camera_in_world(calibration)
        camera = self.estimator._world_in_camera(calibration) @ world
        residuals = checked_residuals(camera, kept, self.estimator.settings)
        covariances = world_pose_covariances(
            world,
            camera_in_world,
            [UndistortedProblem.of(problem) for problem in kept],
            self.estimator.settings.covariance_noise_floor_px,
            self.estimator._refiner.ground_information(),
        )
        for slot, index in enumerate(posed):
            residual = residuals[slot]
            outcomes[index] = (
                self.estimator._rescued_or_failure(frame[index].keypoints, calibration, residual)
                if isinstance(residual, NoPose)
                else SolvedPose(
                    camera_pose=CameraPose.from_matrix(camera[slot]),
                    world_from_robot=world[slot],
                    residual_px=residual,
                    keypoints_used=len(kept[slot]),
                    covariance=covariances[slot],
                    ambiguous=frame[index].ambiguous,
                )
            )

    def _stood_upright(
        self, item: Unrefined, calibration: CameraCalibration, world_from_robot: np.ndarray
    ) -> tuple[PnPProblem, np.ndarray]:
        """(kept problem, T_world_robot) of a refined pose, re-solved where it is tilted (step 5's
        uprightness check under the ground prior); NoPose(not_upright) where nothing upright
        explains the keypoints."""
        if not self.estimator._is_upright(world_from_robot):
            return self.estimator._upright_alternative(
                item.keypoints, item.detection, calibration, None, item.kept, world_from_robot
            )
        return item.kept, world_from_robot
