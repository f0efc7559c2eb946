"""Fixtures for the pose tests: the robot registry, a calibrated camera, exact projections."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from fleetsight.arena.camera import Camera
from fleetsight.common.calibration import CameraCalibration
from fleetsight.common.calibration_file import calibration_from_dict
from fleetsight.robots.registry import load_registry


@pytest.fixture(scope="session")
def registry():
    return load_registry()


@pytest.fixture(scope="session")
def camera() -> Camera:
    """The arena's RealSense-like camera 1.5 m up, looking down, with its small distortion."""
    return Camera.from_preset("d435i_640x480", height=1.5, tilt_deg=10.0)


@pytest.fixture(scope="session")
def calibration(camera) -> CameraCalibration:
    return calibration_from_dict(camera.to_dict())


@pytest.fixture(scope="session")
def world_pose():
    """world_pose(x, y, yaw_deg, roll_deg=0, pitch_deg=0, z=0) -> (4, 4) T_world_robot."""
    return _world_pose


def _world_pose(
    x: float,
    y: float,
    yaw_deg: float,
    roll_deg: float = 0.0,
    pitch_deg: float = 0.0,
    z: float = 0.0,
) -> np.ndarray:
    rotation = cv2.Rodrigues(np.array([[0.0], [0.0], [np.radians(yaw_deg)]]))[0]
    tilt = cv2.Rodrigues(np.array([[np.radians(roll_deg)], [np.radians(pitch_deg)], [0.0]]))[0]
    pose = np.eye(4)
    pose[:3, :3] = rotation @ tilt
    pose[:3, 3] = (x, y, z)
    return pose
