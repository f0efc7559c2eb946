"""The foundation's synthetic camera: box robots driving a circle, seen from above.

This is the simple stand-in for the arena simulator: robots are orange boxes with a white front
marker on a tiled floor, rendered through the configured calibration with sensor noise. Motion is
a pure function of the frame index and the seed, so the same seed gives the same frames. Only
tests and benchmarks may call ``SyntheticScene.robot_poses``; the perception stages see pixels.
"""

from __future__ import annotations

import math
import time

import cv2
import numpy as np

from fleetsight.common.calibration import CameraCalibration
from fleetsight.common.geometry import planar_pose
from fleetsight.common.projection import project
from fleetsight.common.simple_robot import SimpleRobotModel

from .base import CapturedFrame, FrameSource
from .settings import SyntheticSourceSettings

BODY_BGR = (40, 110, 235)
MARKER_BGR = (250, 250, 250)
WHEEL_BGR = (45, 45, 45)
_NOISE_BANK_SIZE = 8
_FLOOR_EXTENT_M = 6.0
_FLOOR_PIXELS_PER_M = 200


class SyntheticScene:
    """Where each robot is at each frame: robots evenly spaced on a circle, driving along it."""

    def __init__(self, settings: SyntheticSourceSettings) -> None:
        self.settings = settings
        rng = np.random.default_rng(settings.seed)
        count = settings.robots
        self._phase = 2 * math.pi * np.arange(count) / max(count, 1) + rng.uniform(0, 2 * math.pi)
        self._radius = settings.formation_radius_m + rng.uniform(-0.05, 0.05, count)
        self._direction = 1.0 if rng.random() < 0.5 else -1.0

    def robot_poses(self, frame_index: int) -> np.ndarray:
        """(N, 3) rows of x [m], y [m], yaw [rad] on the floor at ``frame_index``."""
        t = frame_index / self.settings.fps
        angle = self._phase + self._direction * self.settings.angular_speed_radps * t
        x = self._radius * np.cos(angle)
        y = self._radius * np.sin(angle)
        yaw = angle + self._direction * math.pi / 2
        return np.column_stack([x, y, np.arctan2(np.sin(yaw), np.cos(yaw))])


class SyntheticRenderer:
    """Draws the scene through a calibration: tiled floor, box robots, sensor noise."""

    def __init__(
        self, calibration: CameraCalibration, robot: SimpleRobotModel, noise_sigma: float, seed: int
    ) -> None:
        self.calibration = calibration
        self.robot = robot
        self._floor = self._render_floor()
        rng = np.random.default_rng(seed + 1)
        shape = (_NOISE_BANK_SIZE, calibration.height, calibration.width, 3)
        # A bank of noise frames drawn once: fresh Gaussian noise per frame costs more than
        # the whole render and adds nothing the detector could tell apart.
        self._noise = (
            (rng.normal(0.0, noise_sigma, shape)).astype(np.int16) if noise_sigma else None
        )

    def render(self, poses: np.ndarray, frame_index: int) -> np.ndarray:
        """(H, W, 3) uint8 BGR image of robots at (N, 3) poses (x, y, yaw)."""
        image = self._floor.copy()
        for pose in self._far_to_near(poses):
            self._draw_robot(image, planar_pose(*pose))
        if self._noise is not None:
            noisy = image.astype(np.int16) + self._noise[frame_index % _NOISE_BANK_SIZE]
            image = np.clip(noisy, 0, 255).astype(np.uint8)
        return image

    def _far_to_near(self, poses: np.ndarray) -> np.ndarray:
        camera = np.asarray(self.calibration.position_m)
        distance = np.linalg.norm(
            np.column_stack([poses[:, :2], np.zeros(len(poses))]) - camera, axis=1
        )
        return poses[np.argsort(-distance)]

    def _draw_robot(self, image: np.ndarray, world_from_robot: np.ndarray) -> None:
        robot = self.robot
        half_length, half_width = robot.length_m / 2, robot.width_m / 2
        wheel_length, wheel_width, wheel_height = 0.09, 0.045, 0.07
        for sx in (-1, 1):
            for sy in (-1, 1):
                centre = (
                    sx * (half_length - wheel_length / 2 - 0.01),
                    sy * (half_width + wheel_width / 2),
                )
                self._fill_rectangle(
                    image,
                    world_from_robot,
                    centre,
                    wheel_length,
                    wheel_width,
                    wheel_height,
                    WHEEL_BGR,
                )
        self._fill_rectangle(
            image,
            world_from_robot,
            (0.0, 0.0),
            robot.length_m,
            robot.width_m,
            robot.height_m,
            BODY_BGR,
        )
        self._fill_disc(
            image, world_from_robot, robot.marker_offset_m, robot.marker_radius_m, robot.height_m
        )

    def _fill_rectangle(
        self,
        image: np.ndarray,
        world_from_robot: np.ndarray,
        centre: tuple[float, float],
        length: float,
        width: float,
        height: float,
        colour: tuple[int, int, int],
    ) -> None:
        cx, cy = centre
        corners = np.array(
            [
                [cx + dx * length / 2, cy + dy * width / 2, height, 1.0]
                for dx, dy in ((1, 1), (1, -1), (-1, -1), (-1, 1))
            ]
        )
        pixels = project(self.calibration, (corners @ world_from_robot.T)[:, :3])
        cv2.fillConvexPoly(
            image, np.round(pixels * 16).astype(np.int32), colour, cv2.LINE_AA, shift=4
        )

    def _fill_disc(
        self,
        image: np.ndarray,
        world_from_robot: np.ndarray,
        offset: float,
        radius: float,
        height: float,
    ) -> None:
        angles = np.linspace(0, 2 * math.pi, 24, endpoint=False)
        rim = np.column_stack(
            [
                offset + radius * np.cos(angles),
                radius * np.sin(angles),
                np.full(24, height),
                np.ones(24),
            ]
        )
        pixels = project(self.calibration, (rim @ world_from_robot.T)[:, :3])
        cv2.fillConvexPoly(
            image, np.round(pixels * 16).astype(np.int32), MARKER_BGR, cv2.LINE_AA, shift=4
        )

    def _render_floor(self) -> np.ndarray:
        """The floor texture warped into the image once: the camera does not move."""
        size = int(_FLOOR_EXTENT_M * _FLOOR_PIXELS_PER_M)
        texture = np.full((size, size, 3), (150, 160, 165), np.uint8)
        tile = int(0.5 * _FLOOR_PIXELS_PER_M)
        for i in range(0, size, tile):
            cv2.line(texture, (i, 0), (i, size), (120, 128, 132), 3)
            cv2.line(texture, (0, i), (size, i), (120, 128, 132), 3)
        half = _FLOOR_EXTENT_M / 2
        texture_corners = np.array([[0, 0], [size, 0], [size, size], [0, size]], np.float32)
        world_corners = np.array(
            [[-half, half, 0], [half, half, 0], [half, -half, 0], [-half, -half, 0]]
        )
        image_corners = project(self.calibration, world_corners).astype(np.float32)
        homography = cv2.getPerspectiveTransform(texture_corners, image_corners)
        return cv2.warpPerspective(
            texture,
            homography,
            (self.calibration.width, self.calibration.height),
            flags=cv2.INTER_AREA,
            borderValue=(90, 90, 90),
        )


class SyntheticSource(FrameSource):
    """Frames of a SyntheticScene, stamped with the wall clock at read time."""

    def __init__(
        self,
        settings: SyntheticSourceSettings,
        calibration: CameraCalibration,
        robot: SimpleRobotModel,
    ) -> None:
        self.settings = settings
        self.scene = SyntheticScene(settings)
        self._renderer = SyntheticRenderer(calibration, robot, settings.noise_sigma, settings.seed)
        self.frame_index = 0

    def open(self) -> None:
        """Nothing to open: the scene is computed."""

    @property
    def fps(self) -> float:
        return self.settings.fps

    def read(self) -> CapturedFrame | None:
        if self.settings.frames is not None and self.frame_index >= self.settings.frames:
            return None
        image = self._renderer.render(self.scene.robot_poses(self.frame_index), self.frame_index)
        self.frame_index += 1
        return CapturedFrame(image=image, capture_ns=time.time_ns())
