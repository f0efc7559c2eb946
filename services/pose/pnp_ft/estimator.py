"""PnPFT, the estimator: the steps of Algorithm 1 (see the package docstring) in order, and the
floor solve where they end without a pose."""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from fleetsight.common.calibration import CameraCalibration
from fleetsight.common.geometry import invert
from fleetsight.common.pinhole import camera_matrix, world_from_camera
from fleetsight.proto.messages import Detection, Pose, PoseFailure, Transform
from fleetsight.robots.mirror import mirror_index
from fleetsight.robots.registry import RobotRegistry, RobotType, load_registry

from ..batched_refinement import BatchedRefiner
from ..covariance import world_pose_covariance
from ..errors import NoPose
from ..floor_solve import floor_covariance, solve_on_floor
from ..refinement import PoseRefiner
from ..settings import PnPFTSettings
from ..solvers import CameraPose, PnPProblem
from ..solvers.base import reprojection_rmse
from .ambiguity import resolve_ambiguity
from .consistency import (
    KeypointScores,
    kept_keypoints,
    prior_from_track,
    prior_world_matrix,
    score_keypoints,
)
from .frame import FrameSolve
from .keypoints import DetectedKeypoints, read_keypoints, require_calibration
from .report import SolvedPose, as_pose, checked_residual
from .solve import InitialFit, PoseSolvers
from .upright import disagrees_with_prior, mirrored, tilt_deg, upright

# Failures the floor solve may rescue: PnP lacked keypoints or found no acceptable solution. Bad
# input (unknown class, wrong keypoint count, NaN) stays a failure.
_FLOOR_SOLVE_RESCUES = frozenset({"few_keypoints", "no_solution", "high_residual", "not_upright"})


class PnPFT:
    """One estimator per process; `failures` counts the reasons detections got no pose,
    `floor_solves` the floor solves and `unreliable` the poses flagged so."""

    def __init__(
        self,
        settings: PnPFTSettings | None = None,
        registry: RobotRegistry | None = None,
        seed: int = 0,
    ) -> None:
        self.settings = settings or PnPFTSettings()
        self.registry = registry or load_registry()
        self.failures: Counter[str] = Counter()
        self.floor_solves = 0
        self.unreliable = 0
        self._solvers = PoseSolvers(self.settings, seed)
        self._extrinsics: tuple[tuple[float, ...], tuple[np.ndarray, np.ndarray]] | None = None
        self._intrinsic_cache: tuple[tuple[float, ...], tuple[np.ndarray, np.ndarray]] | None = None
        self._derived = _RegistryTables(self.registry)  # refuses a type without mirror twins
        self._refiner = PoseRefiner(
            self.settings.keypoint_sigma_px,
            self.settings.ground_plane,
            self.settings.depth,
            self.settings.robust_scale_px,
        )
        self._batched = BatchedRefiner(self._refiner)

    def _tables(self) -> _RegistryTables:
        """The tables of the current registry: the service may swap in an edited one."""
        if self._derived.registry is not self.registry:
            self._derived = _RegistryTables(self.registry)
        return self._derived

    def _model_points(self, robot: RobotType) -> np.ndarray:
        """(K, 3) a robot type's model keypoints, m, read-only: built once per registry instead of
        from its keypoint list every detection."""
        return self._tables().per_type("model_points", robot, robot.keypoints_xyz)

    def _edges(self, robot: RobotType) -> np.ndarray:
        """(E, 2) a robot type's skeleton as keypoint indices, built once per registry."""
        return self._tables().per_type("edges", robot, robot.skeleton_indices)

    def _read(self, detection: Detection, calibration: CameraCalibration) -> DetectedKeypoints:
        """Step 1 with the registry's and the calibration's tables kept between detections."""
        return read_keypoints(
            detection, calibration, self.registry, self._model_points, self._intrinsics(calibration)
        )

    def _intrinsics(self, calibration: CameraCalibration) -> tuple[np.ndarray, np.ndarray]:
        """(3, 3) K and (5,) distortion, read-only, built again only when the calibration's
        intrinsics change."""
        key = (
            calibration.fx,
            calibration.fy,
            calibration.cx,
            calibration.cy,
            *calibration.distortion,
        )
        if self._intrinsic_cache is None or self._intrinsic_cache[0] != key:
            matrix = camera_matrix(calibration)
            distortion = np.asarray(calibration.distortion, dtype=np.float64)
            matrix.setflags(write=False)
            distortion.setflags(write=False)
            self._intrinsic_cache = (key, (matrix, distortion))
        return self._intrinsic_cache[1]

    def _mirror(self, robot: RobotType) -> np.ndarray:
        """(K,) the keypoint each of a robot type's keypoints becomes in a mirror image."""
        return self._tables().mirrors[robot.class_id]

    @property
    def minimum_keypoints(self) -> int:
        return self.settings.minimum_keypoints_for_solver

    def estimate(
        self,
        detection: Detection,
        calibration: CameraCalibration | None,
        prior: Transform | np.ndarray | None = None,
        depth_image: np.ndarray | None = None,
        detection_index: int = 0,
    ) -> Pose | PoseFailure:
        """The pose of one detected robot, or the reason it has none (also counted in `failures`).

        prior: the track's last T_world_robot ((4, 4) or a Transform), if any.
        depth_image: (H, W) metres aligned with the colour image, 0 where unknown, if any.
        """
        try:
            calibration = require_calibration(calibration)
            keypoints = self._read(detection, calibration)
            solved = self._solve(keypoints, detection, calibration, prior, depth_image)
        except NoPose as no_pose:
            self.failures[no_pose.reason] += 1
            return PoseFailure(detection_index=detection_index, reason=str(no_pose))
        return as_pose(solved, detection, detection_index, self.settings)

    def estimate_frame(
        self,
        detections: Sequence[Detection],
        calibration: CameraCalibration | None,
        priors: Sequence[Transform | np.ndarray | None] | None = None,
        depth_image: np.ndarray | None = None,
    ) -> list[Pose | PoseFailure]:
        """`estimate` for every detection of one camera frame (detection_index = position),
        the prior refinement and the covariance run for all robots at once
        (batched_refinement.py): the poses, flags and counters of one `estimate` each in order,
        to round-off, at a fraction of the cost. priors: per detection, as `estimate`'s.

        A lone detection (batching one robot costs more than `estimate`: bench pose's frame-cost
        rows), a depth image (per-robot depth samples) or the ground prior off (nothing to refine)
        sends each detection through `estimate`."""
        priors = list(priors) if priors is not None else [None] * len(detections)
        if len(priors) != len(detections):
            raise ValueError(f"{len(priors)} priors for {len(detections)} detections")
        if (
            len(detections) < 2
            or not self.settings.ground_plane.enabled
            or (depth_image is not None and self.settings.depth.enabled)
        ):
            return [
                self.estimate(detection, calibration, prior, depth_image, index)
                for index, (detection, prior) in enumerate(zip(detections, priors, strict=True))
            ]
        return FrameSolve(self).estimate(detections, calibration, priors)

    def _rescued_or_failure(
        self, keypoints: DetectedKeypoints, calibration: CameraCalibration, no_pose: NoPose
    ) -> SolvedPose | NoPose:
        """`_rescued`'s pose, or the NoPose it raised."""
        try:
            return self._rescued(keypoints, calibration, no_pose)
        except NoPose as failure:
            return failure

    def keypoint_scores(
        self,
        detection: Detection,
        calibration: CameraCalibration,
        prior: Transform | np.ndarray | None = None,
    ) -> KeypointScores:
        """Steps 1-3 alone, for diagnostics and tuning: S, G, C and the kept mask; raises NoPose."""
        keypoints = self._read(detection, calibration)
        return self._scores(keypoints, detection, calibration, prior)[1]

    def _camera_in_world(self, calibration: CameraCalibration) -> np.ndarray:
        """(4, 4) T_world_camera, computed once while the calibration's pose stays the same
        (a detection needs it at every step; a reloaded calibration changes the key)."""
        return self._extrinsic_pair(calibration)[0]

    def _world_in_camera(self, calibration: CameraCalibration) -> np.ndarray:
        """(4, 4) T_camera_world, kept as `_camera_in_world` is."""
        return self._extrinsic_pair(calibration)[1]

    def _extrinsic_pair(self, calibration: CameraCalibration) -> tuple[np.ndarray, np.ndarray]:
        key = (*calibration.rotation_xyzw, *calibration.position_m)
        if self._extrinsics is None or self._extrinsics[0] != key:
            matrix = world_from_camera(calibration)
            inverse = invert(matrix)
            matrix.setflags(write=False)  # shared by every step: nobody may change it
            inverse.setflags(write=False)
            self._extrinsics = (key, (matrix, inverse))
        return self._extrinsics[1]

    def _world_up_in_camera(self, calibration: CameraCalibration) -> np.ndarray | None:
        """(3,) the world's up axis in the camera frame where the ground prior holds, else None."""
        if not self.settings.ground_plane.enabled:
            return None
        return self._world_in_camera(calibration)[:3, 2]

    def _solve(
        self,
        keypoints: DetectedKeypoints,
        detection: Detection,
        calibration: CameraCalibration,
        prior: Transform | np.ndarray | None,
        depth_image: np.ndarray | None,
    ) -> SolvedPose:
        """PnP; the floor solve where PnP fails for want of keypoints or of a good solution;
        flagged unreliable where it turns or jumps away from the track's prior."""
        try:
            solved = self._solve_pnp(keypoints, detection, calibration, prior, depth_image)
        except NoPose as no_pose:
            solved = self._rescued(keypoints, calibration, no_pose)
        return self._checked_against(solved, prior)

    def _rescued(
        self, keypoints: DetectedKeypoints, calibration: CameraCalibration, no_pose: NoPose
    ) -> SolvedPose:
        """The floor solve where PnP failed for want of keypoints or of a good solution and the
        ground prior holds; else (or when it finds nothing either) NoPose."""
        floor = self.settings.floor_solve
        if no_pose.reason not in _FLOOR_SOLVE_RESCUES or not (
            floor.enabled and self.settings.ground_plane.enabled
        ):
            raise no_pose
        solved = self._solve_on_floor(keypoints, calibration, no_pose)
        self.floor_solves += 1
        return solved

    def _checked_against(
        self, solved: SolvedPose, prior: Transform | np.ndarray | None
    ) -> SolvedPose:
        """Flagged unreliable (and counted) where it turns or jumps away from the track prior."""
        if disagrees_with_prior(solved.world_from_robot, prior_world_matrix(prior), self.settings):
            solved = replace(solved, unreliable=True)
            self.unreliable += 1
        return solved

    def _solve_pnp(
        self,
        keypoints: DetectedKeypoints,
        detection: Detection,
        calibration: CameraCalibration,
        prior: Transform | np.ndarray | None,
        depth_image: np.ndarray | None,
    ) -> SolvedPose:
        """Steps 2-6 of Algorithm 1 on the keypoints step 1 read, with the uprightness and track
        checks of upright.py."""
        kept, world_from_robot, ambiguous = self._refined(
            keypoints, detection, calibration, prior, depth_image
        )
        checked = self._checked(
            keypoints, detection, calibration, kept, world_from_robot, ambiguous, depth_image
        )
        return checked.solved(
            world_pose_covariance(
                checked.world_from_robot,
                self._camera_in_world(calibration),
                checked.kept,
                self.settings.covariance_noise_floor_px,
                self._refiner.ground_information(),
            )
        )

    def _checked(
        self,
        keypoints: DetectedKeypoints,
        detection: Detection,
        calibration: CameraCalibration,
        kept: PnPProblem,
        world_from_robot: np.ndarray,
        ambiguous: bool,
        depth_image: np.ndarray | None = None,
    ) -> _Checked:
        """Step 5's uprightness check (re-solved upright or mirrored where tilted) and step 6's
        residual check of a refined pose; NoPose where either refuses it."""
        if self.settings.ground_plane.enabled and not self._is_upright(world_from_robot):
            kept, world_from_robot = self._upright_alternative(
                keypoints, detection, calibration, depth_image, kept, world_from_robot
            )
        camera_pose = CameraPose.from_matrix(self._world_in_camera(calibration) @ world_from_robot)
        residual = checked_residual(camera_pose, kept, self.settings)
        return _Checked(camera_pose, world_from_robot, kept, residual, ambiguous)

    def _refined(
        self,
        keypoints: DetectedKeypoints,
        detection: Detection,
        calibration: CameraCalibration,
        prior: Transform | np.ndarray | None,
        depth_image: np.ndarray | None,
    ) -> tuple[PnPProblem, np.ndarray, bool]:
        """Steps 2-5: (the kept keypoints' problem, T_world_robot under the priors, ambiguous)."""
        kept, camera_pose, ambiguous = self._unrefined(keypoints, detection, calibration, prior)
        world_from_robot = self._refiner.with_priors(
            camera_pose, kept, self._camera_in_world(calibration), depth_image
        )
        return kept, world_from_robot, ambiguous

    def _unrefined(
        self,
        keypoints: DetectedKeypoints,
        detection: Detection,
        calibration: CameraCalibration,
        prior: Transform | np.ndarray | None,
    ) -> tuple[PnPProblem, CameraPose, bool]:
        """Steps 2-5 up to the prior refinement: (the kept keypoints' problem, T_camera_robot,
        ambiguous)."""
        kept, camera_pose = self._solved(keypoints, detection, calibration, prior)
        camera_pose, ambiguous = resolve_ambiguity(
            camera_pose, kept, self.settings, self._world_up_in_camera(calibration)
        )
        return kept, camera_pose, ambiguous

    def _solved(
        self,
        keypoints: DetectedKeypoints,
        detection: Detection,
        calibration: CameraCalibration,
        prior: Transform | np.ndarray | None,
    ) -> tuple[PnPProblem, CameraPose]:
        """Steps 2-4: (the kept keypoints' problem, T_camera_robot of the PnP solve on them)."""
        initial, scores = self._scores(keypoints, detection, calibration, prior)
        kept_mask = kept_keypoints(scores, self.settings)
        kept = keypoints.problem.subset(kept_mask)
        return kept, self._solvers.final(kept, initial.pose, kept_mask, initial)

    def _is_upright(self, world_from_robot: np.ndarray) -> bool:
        return tilt_deg(world_from_robot) <= self.settings.ground_plane.max_tilt_deg

    def _upright_alternative(
        self,
        keypoints: DetectedKeypoints,
        detection: Detection,
        calibration: CameraCalibration,
        depth_image: np.ndarray | None,
        kept: PnPProblem,
        world_from_robot: np.ndarray,
    ) -> tuple[PnPProblem, np.ndarray]:
        """A tilted solve under the ground prior, re-solved: refined from the same floor position
        and heading stood upright, and solved anew with left and right swapped (a mirrored
        reading); the upright one that explains its keypoints best, else NoPose(not_upright)."""
        camera_in_world = self._camera_in_world(calibration)
        candidates = [
            (kept, self._refiner.refine(upright(world_from_robot), camera_in_world, kept, None))
        ]
        try:
            mirror = self._mirror(keypoints.robot)
            candidates.append(
                self._refined(
                    mirrored(keypoints, mirror), detection, calibration, None, depth_image
                )[:2]
            )
        except NoPose:
            pass
        scored = [
            (
                reprojection_rmse(CameraPose.from_matrix(invert(camera_in_world) @ pose), problem),
                problem,
                pose,
            )
            for problem, pose in candidates
            if self._is_upright(pose)
        ]
        if not scored:
            raise NoPose(
                "not_upright",
                f"tilted {tilt_deg(world_from_robot):.0f} deg under the ground-plane prior "
                f"(> {self.settings.ground_plane.max_tilt_deg:g}), also when re-solved upright "
                "and with left and right swapped",
            )
        _, problem, pose = min(scored, key=lambda item: item[0])
        return problem, pose

    def _scores(
        self,
        keypoints: DetectedKeypoints,
        detection: Detection,
        calibration: CameraCalibration,
        prior: Transform | np.ndarray | None,
    ) -> tuple[InitialFit, KeypointScores]:
        """Step 2: the prior pose G is measured against (the track's, else the initial solve's),
        and S, G, C."""
        track_pose = prior_from_track(prior, calibration, self._world_in_camera(calibration))
        initial = (
            InitialFit(track_pose, None)
            if track_pose is not None
            else self._solvers.initial_fit(
                keypoints.problem, keypoints.response, self._camera_in_world(calibration)
            )
        )
        scores = score_keypoints(
            keypoints, initial.pose, detection.box_xyxy, self.settings, self._edges(keypoints.robot)
        )
        return initial, scores

    def _solve_on_floor(
        self, keypoints: DetectedKeypoints, calibration: CameraCalibration, pnp_failure: NoPose
    ) -> SolvedPose:
        """The floor solve on the keypoints the detector is confident about; NoPose naming both
        failures when it too finds nothing acceptable."""
        settings = self.settings.floor_solve
        problem = keypoints.problem.subset(keypoints.response >= settings.keypoint_confidence)
        try:
            fit = solve_on_floor(problem, self._camera_in_world(calibration), settings)
            used = problem.subset(fit.inliers)
            camera_pose = CameraPose.from_matrix(
                self._world_in_camera(calibration) @ fit.world_from_robot
            )
            residual = checked_residual(camera_pose, used, self.settings)
        except NoPose as floor_failure:
            raise NoPose(pnp_failure.reason, f"{pnp_failure.detail}; {floor_failure}") from None
        ground = self.settings.ground_plane
        covariance = floor_covariance(
            fit, settings, ground.height_sigma_m, np.deg2rad(ground.tilt_sigma_deg)
        )
        return SolvedPose(
            camera_pose=camera_pose,
            world_from_robot=fit.world_from_robot,
            residual_px=residual,
            keypoints_used=len(used),
            covariance=covariance,
            floor_solve=True,
        )


class _RegistryTables:
    """What PnP-FT derives from one robot registry, rebuilt when the registry is swapped: per
    class id, the mirror index (upright.py), and the model keypoints and skeleton edges (filled
    as types are seen)."""

    def __init__(self, registry: RobotRegistry) -> None:
        self.registry = registry
        classes = [robot.class_id for robot in registry.robot_types]
        self.mirrors = dict(zip(classes, mirror_index(registry), strict=True))
        self._per_type: dict[tuple[str, int], np.ndarray] = {}

    def per_type(self, table: str, robot: RobotType, build: Callable[[], np.ndarray]) -> np.ndarray:
        """``build()`` for this robot type, made once and read-only (every detection of the
        type shares it)."""
        key = (table, robot.class_id)
        if key not in self._per_type:
            array = build()
            array.setflags(write=False)
            self._per_type[key] = array
        return self._per_type[key]


@dataclass(frozen=True)
class _Checked:
    """A refined pose that passed the uprightness and residual checks, before its covariance."""

    camera_pose: CameraPose
    world_from_robot: np.ndarray
    kept: PnPProblem
    residual_px: float
    ambiguous: bool

    def solved(self, covariance: np.ndarray) -> SolvedPose:
        return SolvedPose(
            camera_pose=self.camera_pose,
            world_from_robot=self.world_from_robot,
            residual_px=self.residual_px,
            keypoints_used=len(self.kept),
            covariance=covariance,
            ambiguous=self.ambiguous,
        )
