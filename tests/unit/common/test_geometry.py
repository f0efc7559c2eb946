import math

import numpy as np
import pytest

from fleetsight.common.calibration import CameraCalibration
from fleetsight.common.geometry import (
    invert,
    planar_pose,
    quaternion_from_rotation,
    quaternion_from_yaw,
    rotation_from_quaternion,
    wrap_angle,
    yaw_from_quaternion,
)
from fleetsight.common.projection import pixels_to_plane, project


@pytest.mark.parametrize("yaw", [0.0, 0.3, -2.0, math.pi - 1e-6, 3.0])
def test_yaw_quaternion_round_trip(yaw):
    q = quaternion_from_yaw(yaw)
    assert yaw_from_quaternion(q) == pytest.approx(yaw)
    assert np.allclose(rotation_from_quaternion(q), planar_pose(0, 0, yaw)[:3, :3])


def test_rotation_quaternion_round_trip():
    rng = np.random.default_rng(1)
    for _ in range(50):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        rotation = rotation_from_quaternion(q)
        assert np.allclose(rotation_from_quaternion(quaternion_from_rotation(rotation)), rotation)


def test_invert():
    pose = planar_pose(1.0, -2.0, 0.7)
    assert np.allclose(invert(pose) @ pose, np.eye(4))


def test_wrap_angle():
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)


def test_camera_looking_down_projects_the_origin_to_the_principal_point():
    calibration = CameraCalibration()
    assert np.allclose(project(calibration, np.zeros((1, 3))), [[320, 240]])
    # World +x is image right, world +y is image up.
    right, up = project(calibration, np.array([[0.5, 0, 0], [0, 0.5, 0]]))
    assert right[0] > 320 and up[1] < 240


def test_pixels_to_plane_inverts_project_with_distortion_and_tilt():
    tilt = math.radians(25)
    down = np.diag([1.0, -1.0, -1.0])
    tilted = down @ np.array(
        [[1, 0, 0], [0, math.cos(tilt), -math.sin(tilt)], [0, math.sin(tilt), math.cos(tilt)]]
    )
    calibration = CameraCalibration(
        distortion=[0.05, -0.02, 0.001, 0.0005, 0.0],
        rotation_xyzw=quaternion_from_rotation(tilted),
        position_m=[0.2, -0.5, 1.5],
    )
    points = np.array([[0.1, -0.2, 0.12], [0.4, 0.3, 0.12], [-0.3, 0.0, 0.12]])
    pixels = project(calibration, points)
    assert np.allclose(pixels_to_plane(calibration, pixels, 0.12), points, atol=1e-6)


def test_ray_above_the_horizon_misses_the_floor():
    sideways = CameraCalibration(rotation_xyzw=[0.0, 0.0, 0.0, 1.0])  # looking up
    assert np.isnan(pixels_to_plane(sideways, np.array([[320.0, 240.0]]), 0.0)).all()
