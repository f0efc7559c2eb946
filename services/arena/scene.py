"""The arena as one object: config in, (image, depth, ground truth) per frame index out.

    arena = Arena.from_config({"motion": {"robots": 5}, "camera": {"height_m": 1.5}})
    image_bgr, depth_or_none, truth = arena.render(frame_index)

Frame i is a pure function of (config, i): motion is simulated forward once and cached, and
every per-frame random draw is seeded by (seed, i), so frames can be rendered in any order.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from fleetsight.arena.camera import Camera
from fleetsight.arena.models import RobotModel, build_robot_models
from fleetsight.arena.motion import MotionSimulator, Region, Trajectory, planar_poses_to_matrices
from fleetsight.arena.render import Renderer
from fleetsight.arena.settings import ArenaConfig, CameraConfig
from fleetsight.arena.truth import FrameTruth, SceneRobot, compute_truth
from fleetsight.robots.registry import RobotRegistry, load_registry


def camera_from_config(config: CameraConfig) -> Camera:
    """The camera the settings place (the same computation as the sim camera's calibration)."""
    return Camera.placed(config)


def floor_view_region(camera: Camera, inset: float = 0.0) -> Region:
    """Bounding box (xmin, xmax, ymin, ymax) of the floor the image sees, shrunk by `inset`
    metres."""
    w, h = camera.width, camera.height
    border = np.array(
        [[u, v] for u in np.linspace(0, w - 1, 9) for v in (0, h - 1)]
        + [[u, v] for v in np.linspace(0, h - 1, 9) for u in (0, w - 1)],
        dtype=np.float64,
    )
    rays = cv2.undistortPoints(border.reshape(-1, 1, 2), camera.K, camera.dist).reshape(-1, 2)
    directions = np.column_stack([rays, np.ones(len(rays))]) @ camera.T_world_camera[:3, :3].T
    centre = camera.centre_world
    scale = -centre[2] / np.minimum(directions[:, 2], -1e-3)
    hits = centre[:2] + directions[:, :2] * np.clip(scale, 0, 30.0)[:, None]
    low, high = hits.min(axis=0) + inset, hits.max(axis=0) - inset
    return (float(low[0]), float(high[0]), float(low[1]), float(high[1]))


def default_robot_types(registry: RobotRegistry, count: int) -> list[str]:
    """Robot 0 is the leader type (class 0); the rest cycle through the other types."""
    names = registry.class_names
    others = names[1:] or names
    return [names[0]] + [others[k % len(others)] for k in range(count - 1)]


class Arena:
    """A simulated arena seen by one fixed camera."""

    def __init__(self, config: ArenaConfig | None = None, registry: RobotRegistry | None = None):
        self.config = config or ArenaConfig()
        self.registry = registry or load_registry(self.config.registry_path)
        self.models: dict[str, RobotModel] = build_robot_models(self.registry)
        self.camera = camera_from_config(self.config.camera)
        count = self.config.motion.robots
        self.robot_type_names = self.config.robot_types or default_robot_types(self.registry, count)
        self.robot_ids = np.arange(1, count + 1)
        self.class_ids = np.array([self.models[n].class_id for n in self.robot_type_names])
        drives = [self.models[n].robot.drive for n in self.robot_type_names]
        self.view_region = floor_view_region(self.camera, inset=0.15)
        self.motion = MotionSimulator(
            self.config.motion,
            self.class_ids,
            drives,
            self.view_region,
            self.config.fps,
            np.random.default_rng([self.config.seed, 0x5EED, 0]),
        )
        self._renderer: Renderer | None = None

    @classmethod
    def from_config(
        cls,
        config: ArenaConfig | dict[str, Any] | str | Path | None = None,
        registry: RobotRegistry | None = None,
    ) -> Arena:
        """From a model, a plain dict, or a YAML/JSON file path."""
        if isinstance(config, (str, Path)):
            config = yaml.safe_load(Path(config).read_text(encoding="utf-8")) or {}
        if isinstance(config, dict):
            config = ArenaConfig.model_validate(config)
        return cls(config, registry)

    @property
    def fps(self) -> float:
        return self.config.fps

    @property
    def renderer(self) -> Renderer:
        """Built on first use: truth-only users (the trackers' tests) skip the floor and noise
        tables."""
        if self._renderer is None:
            self._renderer = Renderer(self.camera, self.config.render, self.config.seed)
        return self._renderer

    def time_s(self, frame_index: int) -> float:
        return frame_index / self.config.fps

    def scene_robots(self, frame_index: int) -> list[SceneRobot]:
        poses, velocities = self.motion.state(frame_index)
        matrices = planar_poses_to_matrices(poses)
        return [
            SceneRobot(int(self.robot_ids[k]), self.models[name], matrices[k], velocities[k])
            for k, name in enumerate(self.robot_type_names)
        ]

    def truth(self, frame_index: int) -> FrameTruth:
        """Ground truth only (no pixels rendered)."""
        return compute_truth(
            self.camera, self.scene_robots(frame_index), frame_index, self.time_s(frame_index)
        )

    def render(self, frame_index: int) -> tuple[np.ndarray, np.ndarray | None, FrameTruth]:
        """(image (H, W, 3) uint8 BGR, depth (H, W) float32 metres or None, FrameTruth) for a
        frame."""
        if frame_index < 0:
            raise IndexError("frame_index must be >= 0")
        robots = self.scene_robots(frame_index)
        time_s = self.time_s(frame_index)
        image, depth = self.renderer.render(robots, frame_index, time_s)
        return image, depth, compute_truth(self.camera, robots, frame_index, time_s)

    def trajectory(self, frames: int) -> Trajectory:
        return self.motion.trajectory(frames, self.robot_ids)
