"""Frame by frame: synthetic pixels -> colour blobs -> planar poses -> tracks, against the truth.

Only this test reads the synthetic scene's true poses; the stages see pixels and calibration.
"""

import math

import numpy as np
import pytest

from fleetsight.camera.sources.settings import SyntheticSourceSettings
from fleetsight.camera.sources.synthetic import SyntheticSource
from fleetsight.common.calibration import CameraCalibration
from fleetsight.common.geometry import quaternion_from_rotation, yaw_from_quaternion
from fleetsight.common.pinhole import world_from_camera
from fleetsight.common.simple_robot import SimpleRobotModel
from fleetsight.detector.colour_blob import ColourBlobDetector
from fleetsight.detector.settings import ColourBlobSettings
from fleetsight.pose.planar import PlanarSolver
from fleetsight.pose.settings import PlanarSolverSettings
from fleetsight.proto.messages import Pose
from fleetsight.tracker.nearest import NearestNeighbourTracker, Observation
from fleetsight.tracker.settings import NearestNeighbourSettings


def tilted_calibration(degrees: float) -> CameraCalibration:
    tilt = math.radians(degrees)
    down = np.diag([1.0, -1.0, -1.0])
    about_x = np.array(
        [[1, 0, 0], [0, math.cos(tilt), -math.sin(tilt)], [0, math.sin(tilt), math.cos(tilt)]]
    )
    return CameraCalibration(
        position_m=[0.0, -1.0, 2.0],
        rotation_xyzw=quaternion_from_rotation(down @ about_x),
        distortion=[0.03, -0.01, 0.0, 0.0, 0.0],
    )


def run_pipeline(calibration: CameraCalibration, frames: int, robots: int = 5):
    robot = SimpleRobotModel()
    source = SyntheticSource(SyntheticSourceSettings(robots=robots, seed=3), calibration, robot)
    detector = ColourBlobDetector(ColourBlobSettings())
    solver = PlanarSolver(PlanarSolverSettings(), calibration, robot)
    counter = iter(range(1, 10_000))
    tracker = NearestNeighbourTracker(NearestNeighbourSettings(), lambda: next(counter))
    for index in range(frames):
        truth = source.scene.robot_poses(index)
        image = source.read().image
        detections = detector.detect(image)
        poses = [solver.solve(i, d) for i, d in enumerate(detections)]
        poses = [p for p in poses if isinstance(p, Pose)]
        tracks = tracker.update([Observation.from_pose(p, "world") for p in poses], 1 / 30)
        yield truth, detections, poses, tracks


@pytest.mark.parametrize(
    "calibration",
    [CameraCalibration(), tilted_calibration(20)],
    ids=["straight-down", "tilted-20deg"],
)
def test_poses_match_the_truth(calibration):
    position_errors, yaw_errors = [], []
    for truth, detections, poses, _ in run_pipeline(calibration, frames=20):
        assert len(detections) == len(truth) == len(poses)
        for pose in poses:
            x, y, _ = pose.world.translation_m
            nearest = truth[np.argmin(np.hypot(truth[:, 0] - x, truth[:, 1] - y))]
            position_errors.append(math.hypot(nearest[0] - x, nearest[1] - y))
            yaw_errors.append(
                abs(
                    math.remainder(
                        yaw_from_quaternion(pose.world.rotation_xyzw) - nearest[2], math.tau
                    )
                )
            )
            assert pose.reprojection_error_px < 3.0
            assert "ground_plane_prior" in pose.flags
    # The simple stages: millimetres and a fraction of a degree typically, never worse than
    # 1.5 cm and 5 degrees (measured worst case 0.9 cm and 3.1 degrees with a 20 degree tilt).
    assert np.median(position_errors) < 0.003 and max(position_errors) < 0.015
    assert np.degrees(np.median(yaw_errors)) < 1.0 and np.degrees(max(yaw_errors)) < 5.0


def test_ids_stay_on_their_robots():
    owner: dict[int, int] = {}
    for frame, (truth, _, _, tracks) in enumerate(run_pipeline(CameraCalibration(), frames=150)):
        confirmed = [t for t in tracks if t.state == "confirmed"]
        if frame >= 3:
            assert len(confirmed) == len(truth)
        for track in confirmed:
            x, y, _ = track.pose.translation_m
            robot = int(np.argmin(np.hypot(truth[:, 0] - x, truth[:, 1] - y)))
            assert owner.setdefault(track.track_id, robot) == robot, (
                "a track jumped to another robot"
            )
    assert len(owner) == 5


def test_camera_frame_pose_agrees_with_world_pose():
    calibration = tilted_calibration(15)
    _, _, poses, _ = next(run_pipeline(calibration, frames=1))
    from fleetsight.common.geometry import rotation_from_quaternion, transform

    for pose in poses:
        camera_from_robot = transform(
            rotation_from_quaternion(pose.camera.rotation_xyzw), pose.camera.translation_m
        )
        world_from_robot = transform(
            rotation_from_quaternion(pose.world.rotation_xyzw), pose.world.translation_m
        )
        assert np.allclose(
            world_from_camera(calibration) @ camera_from_robot, world_from_robot, atol=1e-6
        )


def test_empty_floor_gives_no_detections():
    source = SyntheticSource(
        SyntheticSourceSettings(robots=0), CameraCalibration(), SimpleRobotModel()
    )
    assert ColourBlobDetector(ColourBlobSettings()).detect(source.read().image) == []


def test_same_seed_same_frames():
    def first_frame():
        source = SyntheticSource(
            SyntheticSourceSettings(seed=11), CameraCalibration(), SimpleRobotModel()
        )
        return source.read().image

    assert np.array_equal(first_frame(), first_frame())
