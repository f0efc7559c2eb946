"""Camera model: agrees with cv2.projectPoints (distortion included), poses, calibration dict."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from fleetsight.arena.camera import Camera
from fleetsight.common.pinhole import mount_pose


@pytest.mark.parametrize("preset", ["d435i_640x480", "d435i_1920x1080"])
@pytest.mark.parametrize("height, tilt", [(0.5, 0.0), (1.5, 20.0), (2.5, 35.0)])
def test_project_matches_opencv(preset, height, tilt):
    camera = Camera.from_preset(preset, height=height, tilt_deg=tilt, yaw_deg=30.0, x=0.2, y=-0.1)
    rng = np.random.default_rng(1)
    points = np.column_stack(
        [rng.uniform(-1.5, 1.5, 200), rng.uniform(-1.0, 2.5, 200), rng.uniform(0, 0.3, 200)]
    )
    pixels, depth = camera.project(points)
    # Near the image only: far outside it the distortion polynomial explodes and only relative
    # error means anything.
    front = (depth > 0.05) & (
        np.abs(pixels - [camera.width / 2, camera.height / 2]) < [camera.width, camera.height]
    ).all(axis=1)
    T = camera.T_camera_world
    expected, _ = cv2.projectPoints(
        points[front].reshape(-1, 1, 3),
        cv2.Rodrigues(T[:3, :3])[0],
        T[:3, 3],
        camera.K,
        camera.dist,
    )
    assert np.abs(pixels[front] - expected.reshape(-1, 2)).max() < 1e-6
    assert np.any(camera.dist != 0)


def test_presets_look_like_a_d435i():
    small, large = Camera.from_preset("d435i_640x480"), Camera.from_preset("d435i_1920x1080")
    assert (small.width, small.height, large.width, large.height) == (640, 480, 1920, 1080)
    assert abs(small.K[0, 0] - 615) < 5 and abs(large.K[0, 0] - 1380) < 10
    assert abs(np.asarray(small.dist)).max() < 0.2


def test_mount_pose_is_rigid_and_looks_down():
    pose = mount_pose(1.5, tilt_deg=0.0)
    assert np.allclose(pose[:3, :3] @ pose[:3, :3].T, np.eye(3)) and np.isclose(
        np.linalg.det(pose[:3, :3]), 1.0
    )
    camera = Camera.from_preset(height=1.5)
    pixels, depth = camera.project(np.zeros((1, 3)))
    assert np.allclose(depth, 1.5) and np.allclose(pixels, [[320, 240]], atol=1e-9)
    ahead, _ = camera.project(np.array([[0.0, 0.5, 0.0]]))
    assert ahead[0, 1] < 240  # world +Y is image up
    tilted = Camera.from_preset(height=1.5, tilt_deg=30.0)
    centre_ray_hit = np.array([0.0, 1.5 * np.tan(np.deg2rad(30.0)), 0.0])
    assert np.allclose(tilted.project(centre_ray_hit[None])[0], [[320, 240]], atol=1e-6)


def test_world_to_camera_inverts_pose():
    camera = Camera.from_preset(height=2.0, tilt_deg=25.0, yaw_deg=-40.0)
    points = np.random.default_rng(0).normal(size=(10, 3))
    back = (
        camera.world_to_camera(points) @ camera.T_world_camera[:3, :3].T
    ) + camera.T_world_camera[:3, 3]
    assert np.allclose(back, points)


def test_calibration_dict_roundtrip():
    camera = Camera.from_preset("d435i_1920x1080", camera_id="ceiling", height=2.2, tilt_deg=10.0)
    data = camera.to_dict()
    assert set(data) == {"camera_id", "width", "height", "K", "dist", "T_world_camera"}
    assert np.array(data["K"]).shape == (3, 3) and len(data["dist"]) == 5
    again = Camera.from_dict(data)
    assert again.camera_id == "ceiling" and np.allclose(again.T_world_camera, camera.T_world_camera)
    with pytest.raises(ValueError):
        Camera.from_dict({**data, "extra": 1})


def test_pixel_rays_reproject_to_their_pixels():
    camera = Camera.from_preset(height=1.0)
    rays = camera.pixel_rays()
    sample = rays[::53, ::71].reshape(-1, 2).astype(np.float64)
    pixels, _ = camera.project_camera_points(np.column_stack([sample, np.ones(len(sample))]))
    v, u = np.meshgrid(np.arange(0, 480, 53), np.arange(0, 640, 71), indexing="ij")
    assert np.abs(pixels - np.column_stack([u.ravel(), v.ravel()])).max() < 1e-3
