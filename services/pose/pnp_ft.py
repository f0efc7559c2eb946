"""PnP-FT: keypoint filtering by detector confidence and skeleton consistency, then PnP.

The seed's Algorithm 1 (../shared/papers/yolpnp-ft.txt, section 3.2.2), per detection:

  1. K2D <- the detector's keypoints (validated: finite, one row per model keypoint, in the image);
  2. C(k) = alpha S(k) + beta G(k), with S the detector's confidence and
     G(k) = exp(-(1/|N(k)|) sum_{j in N(k)} | ||k - k_j|| - d_kj | / sigma), where N(k) are k's
     skeleton neighbours, d_kj their image distance with the robot model projected at a prior pose
     (the track's last pose when given, else an initial solve on all confident keypoints) and
     sigma = sigma_fraction x the detection's size (box diagonal, pixels);
  3. keep keypoints with C >= tau; with fewer than the solver's minimum (4; DLT 6), no pose;
  4. match them to the model's 3D keypoints and solve PnP (optionally in RANSAC), refine with LM;
  5. test the planar flip for ambiguity, apply the optional ground-plane and depth priors;
  6. check the reprojection error ourselves, compute the covariance, report flags.

Our addition (floor_solve.py): where step 3 leaves too few keypoints, or the solve fails, and the
ground-plane prior holds, (x, y, yaw) come from two or more confident keypoints on the floor
(flag `floor_solve`, counted in `floor_solves`), so a robot half out of the image keeps a pose.

Perception reads pixels only: nothing here touches the simulator's ground truth.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np
from pydantic import Field

from fleetsight.common.calibration import CameraCalibration
from fleetsight.common.geometry import (
    invert,
    quaternion_from_rotation,
    rotation_from_quaternion,
    transform,
)
from fleetsight.common.pinhole import camera_matrix, world_from_camera
from fleetsight.common.settings import StrictModel
from fleetsight.proto.messages import Detection, Pose, PoseFailure, Transform
from fleetsight.robots.registry import RobotRegistry, RobotType, load_registry

from .covariance import world_pose_covariance
from .errors import NoPose, SolverFailed
from .floor_solve import FloorSolveSettings, floor_covariance, solve_on_floor
from .refinement import DepthSettings, GroundPlaneSettings, PoseRefiner, sample_depth
from .solvers import (
    CameraPose,
    PnPProblem,
    RansacSolver,
    Solver,
    SolverName,
    make_solver,
    refine_lm,
)
from .solvers.base import project, reprojection_rmse

NAME = "pnp_ft"


@dataclass(frozen=True)
class KeypointScores:
    """Per keypoint (K,): detector response S, geometric consistency G, C = alpha S + beta G, C >= tau."""

    response: np.ndarray
    consistency: np.ndarray
    confidence: np.ndarray
    kept: np.ndarray


class PnPFTSettings(StrictModel):
    """Defaults chosen by `fleetsight bench pnp-ft` on training seeds (docs/pose.md)."""

    type: Literal["pnp_ft"] = NAME
    alpha: float = Field(0.5, ge=0, description="weight of the detector's keypoint confidence S")
    beta: float = Field(0.5, ge=0, description="weight of the geometric consistency G")
    sigma_fraction: float = Field(
        0.04, gt=0, description="sigma of G as a fraction of the box diagonal"
    )
    tau: float = Field(0.6, ge=0, description="keep keypoints with C >= tau")
    initial_confidence: float = Field(
        0.3,
        ge=0,
        le=1,
        description="S needed to enter the initial solve and to serve as a neighbour in G",
    )
    consistency_passes: int = Field(
        2,
        ge=1,
        le=5,
        description="pass n>1 judges each keypoint only by "
        "neighbours that passed pass n-1, so an outlier stops dragging its "
        "neighbours' G down",
    )
    initial_solve_ransac: bool = Field(True, description="robust initial solve (no track prior)")
    solver: SolverName = "sqpnp"
    ransac: bool = Field(False, description="run the final solve inside RANSAC")
    ransac_threshold_px: float = Field(4.0, gt=0)
    ransac_iterations: int = Field(60, ge=1)
    refine_lm: bool = True
    minimum_keypoints: int = Field(4, ge=4, description="for every solver but DLT")
    minimum_keypoints_dlt: int = Field(6, ge=6)
    few_keypoints_below: int = Field(8, ge=4, description="flag few_keypoints under this many")
    high_residual_px: float = Field(3.0, gt=0, description="flag high_residual above this RMSE")
    max_residual_px: float = Field(12.0, gt=0, description="no pose above this RMSE")
    ambiguity_ratio: float = Field(
        1.5, ge=1, description="flip solution within this RMSE ratio: ambiguous"
    )
    ambiguity_min_angle_deg: float = Field(
        5.0, gt=0, description="flips closer than this are the same pose"
    )
    keypoint_sigma_px: float = Field(
        1.0, gt=0, description="keypoint noise assumed by the prior refinement"
    )
    covariance_noise_floor_px: float = Field(
        0.5, gt=0, description="smallest pixel sigma the covariance assumes"
    )
    ground_plane: GroundPlaneSettings = Field(default_factory=GroundPlaneSettings)
    depth: DepthSettings = Field(default_factory=DepthSettings)
    floor_solve: FloorSolveSettings = Field(default_factory=FloorSolveSettings)


# Failures the floor solve may rescue: PnP lacked keypoints or found no acceptable solution. Bad
# input (unknown class, wrong keypoint count, NaN) stays a failure.
_FLOOR_SOLVE_RESCUES = frozenset({"few_keypoints", "no_solution", "high_residual"})


class PnPFT:
    """One estimator per process; `failures` counts the reasons detections got no pose."""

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
        self._solver = self._make_solver(seed)
        self._initial_solver: Solver = RansacSolver(
            make_solver(self.settings.solver),
            self.settings.ransac_threshold_px,
            self.settings.ransac_iterations,
            seed + 1,
        )
        self._refiner = PoseRefiner(
            self.settings.keypoint_sigma_px, self.settings.ground_plane, self.settings.depth
        )

    def _make_solver(self, seed: int) -> Solver:
        solver = make_solver(self.settings.solver)
        if self.settings.ransac:
            return RansacSolver(
                solver, self.settings.ransac_threshold_px, self.settings.ransac_iterations, seed
            )
        return solver

    @property
    def minimum_keypoints(self) -> int:
        return (
            self.settings.minimum_keypoints_dlt
            if self.settings.solver == "dlt"
            else self.settings.minimum_keypoints
        )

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
            return self._estimate(detection, calibration, prior, depth_image, detection_index)
        except NoPose as no_pose:
            self.failures[no_pose.reason] += 1
            return PoseFailure(detection_index=detection_index, reason=str(no_pose))

    def keypoint_scores(
        self,
        detection: Detection,
        calibration: CameraCalibration,
        prior: Transform | np.ndarray | None = None,
    ) -> KeypointScores:
        """Steps 1-3 alone, for diagnostics and tuning: S, G, C and the kept mask; raises NoPose."""
        return self._score_keypoints(detection, calibration, prior)[2]

    def _score_keypoints(
        self,
        detection: Detection,
        calibration: CameraCalibration,
        prior: Transform | np.ndarray | None,
    ) -> tuple[PnPProblem, CameraPose, KeypointScores]:
        """Steps 1-3: the validated problem, the prior pose G was measured against, and S, G, C."""
        robot = self._robot_type(detection)
        keypoints = self._keypoint_rows(detection, robot)
        problem = PnPProblem(
            robot.keypoints_xyz(),
            keypoints[:, :2],
            camera_matrix(calibration),
            np.asarray(calibration.distortion, dtype=np.float64),
        )
        response = self._detector_response(keypoints, calibration)
        prior_pose = self._prior_pose(prior, calibration) or self._initial_solve(problem, response)
        consistency, confidence = self._confidence(problem, response, robot, prior_pose, detection)
        return (
            problem,
            prior_pose,
            KeypointScores(response, consistency, confidence, confidence >= self.settings.tau),
        )

    def _estimate(
        self,
        detection: Detection,
        calibration: CameraCalibration | None,
        prior: Transform | np.ndarray | None,
        depth_image: np.ndarray | None,
        index: int,
    ) -> Pose:
        calibration = self._require_calibration(calibration)
        try:
            return self._estimate_pnp(detection, calibration, prior, depth_image, index)
        except NoPose as no_pose:
            floor = self.settings.floor_solve
            if no_pose.reason not in _FLOOR_SOLVE_RESCUES or not (
                floor.enabled and self.settings.ground_plane.enabled
            ):
                raise
            pose = self._estimate_on_floor(detection, calibration, index, no_pose)
            self.floor_solves += 1
            return pose

    def _estimate_pnp(
        self,
        detection: Detection,
        calibration: CameraCalibration,
        prior: Transform | np.ndarray | None,
        depth_image: np.ndarray | None,
        index: int,
    ) -> Pose:
        problem, prior_pose, scores = self._score_keypoints(detection, calibration, prior)
        kept = self._filter(scores.confidence)
        kept_problem = problem.subset(kept)
        camera_pose = self._solve(kept_problem, prior_pose)
        camera_pose, ambiguous = self._resolve_ambiguity(camera_pose, kept_problem)
        world_from_robot = self._apply_priors(camera_pose, kept_problem, calibration, depth_image)
        camera_pose = CameraPose.from_matrix(
            invert(world_from_camera(calibration)) @ world_from_robot
        )
        residual = self._checked_residual(camera_pose, kept_problem)
        covariance = world_pose_covariance(
            world_from_robot,
            world_from_camera(calibration),
            kept_problem,
            self.settings.covariance_noise_floor_px,
            self._refiner.ground_information(),
        )
        return self._as_pose(
            index,
            detection,
            camera_pose,
            world_from_robot,
            residual,
            len(kept_problem),
            covariance,
            ambiguous,
        )

    def _estimate_on_floor(
        self, detection: Detection, calibration: CameraCalibration, index: int, pnp_failure: NoPose
    ) -> Pose:
        """The floor solve on the keypoints the detector is confident about; NoPose naming both
        failures when it too finds nothing acceptable."""
        robot = self._robot_type(detection)
        keypoints = self._keypoint_rows(detection, robot)
        confident = (
            self._detector_response(keypoints, calibration)
            >= self.settings.floor_solve.keypoint_confidence
        )
        problem = PnPProblem(
            robot.keypoints_xyz(),
            keypoints[:, :2],
            camera_matrix(calibration),
            np.asarray(calibration.distortion, dtype=np.float64),
        ).subset(confident)
        try:
            fit = solve_on_floor(problem, world_from_camera(calibration), self.settings.floor_solve)
            used = problem.subset(fit.inliers)
            camera_pose = CameraPose.from_matrix(
                invert(world_from_camera(calibration)) @ fit.world_from_robot
            )
            residual = self._checked_residual(camera_pose, used)
        except NoPose as floor_failure:
            raise NoPose(pnp_failure.reason, f"{pnp_failure.detail}; {floor_failure}") from None
        ground = self.settings.ground_plane
        covariance = floor_covariance(
            fit, self.settings.floor_solve, ground.height_sigma_m, np.deg2rad(ground.tilt_sigma_deg)
        )
        return self._as_pose(
            index,
            detection,
            camera_pose,
            fit.world_from_robot,
            residual,
            len(used),
            covariance,
            False,
            floor_solve=True,
        )

    # ------------------------------------------------------------------ step 1: the input
    @staticmethod
    def _require_calibration(calibration: CameraCalibration | None) -> CameraCalibration:
        if calibration is None:
            raise NoPose(
                "no_calibration", "no calibration for this camera (missing or unreadable file)"
            )
        return calibration

    def _robot_type(self, detection: Detection) -> RobotType:
        try:
            return self.registry.by_class_id(detection.class_id)
        except KeyError:
            raise NoPose(
                "unknown_class", f"class id {detection.class_id} is not in the robot registry"
            ) from None

    @staticmethod
    def _keypoint_rows(detection: Detection, robot: RobotType) -> np.ndarray:
        """(K, 3) x_px, y_px, confidence, refused when non-finite or of the wrong count."""
        try:
            keypoints = np.asarray(detection.keypoints, dtype=np.float64).reshape(-1, 3)
        except (TypeError, ValueError):
            raise NoPose(
                "invalid_keypoints", "keypoints are not rows of [x, y, confidence]"
            ) from None
        expected = len(robot.keypoints)
        if len(keypoints) != expected:
            raise NoPose(
                "keypoint_count",
                f"{robot.name} has {expected} keypoints, detection has {len(keypoints)}",
            )
        if not (np.all(np.isfinite(keypoints)) and np.all(np.isfinite(detection.box_xyxy))):
            raise NoPose("non_finite", "keypoints or box contain NaN or infinite values")
        return keypoints

    @staticmethod
    def _detector_response(keypoints: np.ndarray, calibration: CameraCalibration) -> np.ndarray:
        """(K,) S(k): the detector's confidence clipped to [0, 1], zero for pixels outside the image."""
        x, y = keypoints[:, 0], keypoints[:, 1]
        inside = (
            (x >= -0.5)
            & (x < calibration.width - 0.5)
            & (y >= -0.5)
            & (y < calibration.height - 0.5)
        )
        return np.where(inside, np.clip(keypoints[:, 2], 0.0, 1.0), 0.0)

    # ------------------------------------------------------------------ step 2: C(k)
    @staticmethod
    def _prior_pose(
        prior: Transform | np.ndarray | None, calibration: CameraCalibration
    ) -> CameraPose | None:
        if prior is None:
            return None
        if isinstance(prior, Transform):
            prior = transform(rotation_from_quaternion(prior.rotation_xyzw), prior.translation_m)
        matrix = np.asarray(prior, dtype=np.float64)
        if matrix.shape != (4, 4) or not np.all(np.isfinite(matrix)):
            return None
        pose = CameraPose.from_matrix(invert(world_from_camera(calibration)) @ matrix)
        return pose if pose.translation[2] > 0 else None

    def _initial_solve(self, problem: PnPProblem, response: np.ndarray) -> CameraPose:
        """A first pose from every keypoint the detector is confident about (no track prior)."""
        confident = response >= self.settings.initial_confidence
        if confident.sum() < self.minimum_keypoints:
            raise NoPose(
                "few_keypoints",
                f"{int(confident.sum())} confident keypoints, {self.minimum_keypoints} needed",
            )
        subset = problem.subset(confident)
        solver = (
            self._initial_solver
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

    def _confidence(
        self,
        problem: PnPProblem,
        response: np.ndarray,
        robot: RobotType,
        prior_pose: CameraPose,
        detection: Detection,
    ) -> tuple[np.ndarray, np.ndarray]:
        """(G, C) per keypoint (K,): C = alpha S + beta G, G re-judged by the survivors each pass."""
        sigma = self.settings.sigma_fraction * self._detection_size_px(
            detection, problem.image_points, response
        )
        edges = robot.skeleton_indices()
        expected_pixels = project(prior_pose, problem)
        expected = np.linalg.norm(
            expected_pixels[edges[:, 0]] - expected_pixels[edges[:, 1]], axis=1
        )
        observed = np.linalg.norm(
            problem.image_points[edges[:, 0]] - problem.image_points[edges[:, 1]], axis=1
        )
        deviation = np.abs(observed - expected) / sigma
        judges = response >= self.settings.initial_confidence
        for _ in range(self.settings.consistency_passes):
            consistency = self._geometric_consistency(edges, deviation, judges)
            confidence = self.settings.alpha * response + self.settings.beta * consistency
            judges = confidence >= self.settings.tau
        return consistency, confidence

    @staticmethod
    def _geometric_consistency(
        edges: np.ndarray, deviation: np.ndarray, present: np.ndarray
    ) -> np.ndarray:
        """(K,) G(k) = exp(-mean over present neighbours of |observed - expected| / sigma).

        edges: (E, 2) skeleton; deviation: (E,) per edge, in sigmas; present: (K,) neighbours that
        may vouch. 0 for a keypoint with no present neighbour: nothing vouches for it.
        """
        total, count = np.zeros(len(present)), np.zeros(len(present))
        for end, other in ((0, 1), (1, 0)):
            counts_here = present[edges[:, other]]
            np.add.at(total, edges[:, end], np.where(counts_here, deviation, 0.0))
            np.add.at(count, edges[:, end], counts_here.astype(float))
        with np.errstate(invalid="ignore", divide="ignore"):
            consistency = np.exp(-total / count)
        return np.where(count > 0, consistency, 0.0)

    @staticmethod
    def _detection_size_px(detection: Detection, pixels: np.ndarray, response: np.ndarray) -> float:
        """The box diagonal, or the confident keypoints' spread when the box is degenerate."""
        x1, y1, x2, y2 = detection.box_xyxy
        size = float(np.hypot(x2 - x1, y2 - y1))
        if size < 2.0:
            present = pixels[response > 0]
            size = float(np.linalg.norm(np.ptp(present, axis=0))) if len(present) else 0.0
        if size < 2.0:
            raise NoPose("degenerate_detection", "box and keypoints span under 2 pixels")
        return size

    # ------------------------------------------------------------------ step 3: filter
    def _filter(self, confidence: np.ndarray) -> np.ndarray:
        """(K,) bool: C(k) >= tau, refused when fewer than the solver needs."""
        kept = confidence >= self.settings.tau
        if kept.sum() < self.minimum_keypoints:
            raise NoPose(
                "few_keypoints",
                f"{int(kept.sum())} keypoints pass C >= {self.settings.tau}, "
                f"{self.settings.solver} needs {self.minimum_keypoints}",
            )
        return kept

    # ------------------------------------------------------------------ step 4: PnP
    def _solve(self, problem: PnPProblem, prior_pose: CameraPose) -> CameraPose:
        """The best candidate by our own reprojection error, LM-refined."""
        try:
            candidates = self._solver.solve(problem, prior_pose)
        except SolverFailed as failure:
            raise NoPose("no_solution", str(failure)) from failure
        if self.settings.refine_lm:
            candidates = [refine_lm(c, problem) for c in candidates]
        best = min(candidates, key=lambda c: reprojection_rmse(c, problem))
        if not np.isfinite(reprojection_rmse(best, problem)):
            raise NoPose("no_solution", "every solution puts keypoints behind the camera")
        return best

    # ------------------------------------------------------------------ step 5: ambiguity and priors
    def _resolve_ambiguity(self, pose: CameraPose, problem: PnPProblem) -> tuple[CameraPose, bool]:
        """(better of pose and its planar flip, whether the other explains the keypoints nearly as well)."""
        flipped = _planar_flip(pose, problem.object_points)
        if flipped is None:
            return pose, False
        flipped = refine_lm(flipped, problem)
        errors = reprojection_rmse(pose, problem), reprojection_rmse(flipped, problem)
        best, other = (pose, flipped) if errors[0] <= errors[1] else (flipped, pose)
        best_error, other_error = min(errors), max(errors)
        apart = (
            _rotation_angle_deg(best.rotation.T @ other.rotation)
            > self.settings.ambiguity_min_angle_deg
        )
        near = other_error <= self.settings.ambiguity_ratio * max(
            best_error, self.settings.covariance_noise_floor_px
        )
        return best, bool(apart and near)

    def _apply_priors(
        self,
        pose: CameraPose,
        problem: PnPProblem,
        calibration: CameraCalibration,
        depth_image: np.ndarray | None,
    ) -> np.ndarray:
        """(4, 4) T_world_robot, refined under the ground-plane and depth priors when they apply."""
        world_from_robot = world_from_camera(calibration) @ pose.matrix
        depth = None
        if depth_image is not None and self.settings.depth.enabled:
            predicted = problem.object_points @ pose.rotation[2] + pose.translation[2]
            depth = sample_depth(
                np.asarray(depth_image),
                problem.image_points,
                problem.object_points,
                predicted,
                self.settings.depth,
            )
        if depth is None and not self.settings.ground_plane.enabled:
            return world_from_robot
        return self._refiner.refine(
            world_from_robot, world_from_camera(calibration), problem, depth
        )

    # ------------------------------------------------------------------ step 6: check and report
    def _checked_residual(self, pose: CameraPose, problem: PnPProblem) -> float:
        residual = reprojection_rmse(pose, problem)
        if not residual <= self.settings.max_residual_px:
            raise NoPose(
                "high_residual",
                f"reprojection RMSE {residual:.1f} px > {self.settings.max_residual_px} px",
            )
        return residual

    def _as_pose(
        self,
        index: int,
        detection: Detection,
        camera_pose: CameraPose,
        world_from_robot: np.ndarray,
        residual: float,
        used: int,
        covariance: np.ndarray,
        ambiguous: bool,
        floor_solve: bool = False,
    ) -> Pose:
        flags: list[str] = ["floor_solve"] if floor_solve else []
        if ambiguous:
            flags.append("ambiguous")
        if used < self.settings.few_keypoints_below:
            flags.append("few_keypoints")
        if residual > self.settings.high_residual_px:
            flags.append("high_residual")
        if self.settings.ground_plane.enabled:
            flags.append("ground_plane_prior")
        return Pose(
            detection_index=index,
            class_id=detection.class_id,
            class_name=detection.class_name,
            score=detection.score,
            camera=as_transform(camera_pose.matrix),
            world=as_transform(world_from_robot),
            reprojection_error_px=residual,
            keypoints_used=used,
            covariance=covariance.tolist() if np.all(np.isfinite(covariance)) else None,
            flags=flags,
        )


def as_transform(matrix: np.ndarray) -> Transform:
    """Wire Transform of a (4, 4) rigid transform."""
    return Transform(
        translation_m=[float(v) for v in matrix[:3, 3]],
        rotation_xyzw=quaternion_from_rotation(matrix[:3, :3]),
    )


def _planar_flip(pose: CameraPose, object_points: np.ndarray) -> CameraPose | None:
    """The pose with the robot's up axis mirrored about the viewing ray (the flat-object ambiguity).

    A nearly flat object seen from afar projects almost the same when its normal is reflected
    about the line of sight through its centre; rotating about the keypoints' centroid keeps
    that centre in place. None when the normal already lies along the ray (no distinct flip).
    """
    centroid = object_points.mean(axis=0)
    centre_camera = pose.rotation @ centroid + pose.translation
    ray = centre_camera / np.linalg.norm(centre_camera)
    normal = pose.rotation[:, 2]
    mirrored = 2 * float(normal @ ray) * ray - normal
    axis = np.cross(normal, mirrored)
    if np.linalg.norm(axis) < 1e-6:
        return None
    angle = float(np.arccos(np.clip(normal @ mirrored, -1.0, 1.0)))
    turn = cv2.Rodrigues((axis / np.linalg.norm(axis) * angle).reshape(3, 1))[0]
    rotation = turn @ pose.rotation
    return CameraPose(rotation, centre_camera - rotation @ centroid)


def _rotation_angle_deg(rotation: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(rotation) - 1) / 2, -1.0, 1.0))))
