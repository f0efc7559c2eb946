"""CPU renderer: textured floor, soft shadows, flat-shaded robots, sensor effects, optional depth.

Occlusion is exact without a colour z-buffer: robots are ordered by separating planes between
their bounding boxes, and the parts inside a robot by separating planes between parts (see
ordering.py); each convex part draws only its front faces. Depth, when asked for, comes from a
face-id buffer drawn in the same order and each face's plane, evaluated at every pixel's ray.

Straight polygon edges between distorted vertices approximate the (small) lens distortion
inside a face; vertices, keypoints and the floor are distorted exactly.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from fleetsight.arena.camera import Camera
from fleetsight.arena.effects import (
    DepthSensor,
    Lighting,
    SensorNoise,
    blur_region,
    jpeg_roundtrip,
    line_kernel,
    sample_effects,
)
from fleetsight.arena.floor import FLOOR_STYLES, build_floor_texture, render_floor
from fleetsight.arena.models import RobotModel
from fleetsight.arena.ordering import (
    SeparatingPlanes,
    all_pairs,
    drawing_order,
    find_separating_planes,
)
from fleetsight.arena.settings import RenderConfig
from fleetsight.arena.truth import SceneRobot

_NEAR_M = 0.05
_MIN_FACE_AREA_PX = 0.2
_SHADOW_SOFTNESS_M = 0.025  # blur width of the contact shadow on the floor
_SHIFT = 4  # fillConvexPoly sub-pixel bits: vertices land within 1/16 px of their projection
_BOX_FACE_NORMALS = np.array(
    [[-1, 0, 0], [1, 0, 0], [0, -1, 0], [0, 1, 0], [0, 0, -1], [0, 0, 1]], dtype=np.float64
)


@dataclass
class _Projected:
    """A robot's mesh in this frame: camera-frame vertices and their pixels."""

    robot: SceneRobot
    pixels16: np.ndarray  # (V, 2) int32, pixels * 16
    pixels: np.ndarray  # (V, 2) float
    front: np.ndarray  # (F,) bool, face faces the camera and is in front of it
    normals_camera: np.ndarray  # (F, 3)
    plane_offsets: np.ndarray  # (F,) n . x = d in the camera frame
    box: tuple[int, int, int, int] | None  # clipped pixel box, None if off-image
    shadow_pixels: np.ndarray | None  # (K, 2) shadow outline; None if behind the camera
    blur_pixels: np.ndarray | None  # (2, 2) robot centre at the start and end of the exposure
    pixels_per_metre: float  # image scale at the robot's floor outline


class Renderer:
    """Renders robots on one camera's floor; build once per sequence (floor, noise tables)."""

    def __init__(self, camera: Camera, config: RenderConfig | None = None, seed: int = 0):
        self.camera, self.config = camera, config or RenderConfig()
        rng = np.random.default_rng([seed, 0x5EED, 1])
        self.rays = camera.pixel_rays()
        style = self.config.floor_style
        style = FLOOR_STYLES[int(rng.integers(len(FLOOR_STYLES)))] if style == "random" else style
        self.floor = render_floor(
            camera, self.rays, build_floor_texture(camera, self.rays, rng, style)
        )
        self.lighting = Lighting.sample(self.config.lighting, rng)
        self.effects = sample_effects(self.config.effects, rng)
        shape = (camera.height, camera.width)
        self.noise = SensorNoise(shape, self.effects["noise_sigma"], rng)
        depth = self.config.depth
        self.depth_sensor = (
            DepthSensor(shape, depth.noise, depth.holes, rng) if depth.enabled else None
        )
        self.seed = seed
        self._part_orders: dict[tuple[str, bytes], list[int]] = {}
        self._line_type = cv2.LINE_AA if self.config.effects.antialias else cv2.LINE_8

    # ------------------------------------------------------------------ public
    def render(
        self, robots: Sequence[SceneRobot], frame_index: int = 0, time_s: float = 0.0
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """(image (H, W, 3) uint8 BGR, depth (H, W) float32 metres or None) for robots at these
        poses."""
        frame_rng = np.random.default_rng([self.seed, 0x5EED, 2, frame_index])
        gain = self.lighting.gain_at(time_s)
        image = cv2.LUT(
            self.floor.image_bgr, np.clip(np.arange(256) * gain, 0, 255).astype(np.uint8)
        )
        projected = self._project_all(robots)
        self._draw_shadows(image, projected)
        want_depth = self.depth_sensor is not None
        face_ids = np.full(image.shape[:2], -1, np.int32) if want_depth else None
        mask = np.zeros(image.shape[:2], np.uint8)
        first_face, planes = 0, []
        for index in self._robot_order(robots):
            item = projected[index]
            if item.box is not None:
                self._draw_robot(image, item, gain, face_ids, first_face, mask)
            planes.append((first_face, item))
            first_face += len(item.front)
        depth = self._depth(face_ids, planes, frame_rng) if face_ids is not None else None
        image = self.noise.apply(image, frame_rng)
        if self.config.effects.jpeg_quality is not None:
            image = jpeg_roundtrip(image, self.config.effects.jpeg_quality)
        return image, depth

    # ------------------------------------------------------------------ geometry
    def _project_all(self, robots: Sequence[SceneRobot]) -> list[_Projected]:
        """Project every robot's vertices, shadow corners and blur end points in one call."""
        if not robots:
            return []
        transforms = [self.camera.T_camera_world @ r.T_world_robot for r in robots]
        points = [self._robot_frame_points(r, T) for r, T in zip(robots, transforms, strict=True)]
        pixels, depth = self.camera.project_camera_points(np.concatenate(points))
        bounds = np.cumsum([0] + [len(p) for p in points])
        return [
            self._project(r, T, pixels[a:b], depth[a:b])
            for r, T, a, b in zip(robots, transforms, bounds[:-1], bounds[1:], strict=True)
        ]

    def _robot_frame_points(self, robot: SceneRobot, T_camera_robot: np.ndarray) -> np.ndarray:
        """Camera-frame (V + K + 2, 3): mesh vertices, K shadow-outline points, 2 motion-blur end
        points."""
        model, rotation_world = robot.model, robot.T_world_robot[:3, :3]
        shadow_shift = rotation_world.T @ np.append(
            self.lighting.shadow_offset(model.bounds[1, 2] * 0.3), 0.0
        )
        shadow = model.footprint + shadow_shift
        velocity = robot.velocity
        blur_shift = (
            rotation_world.T
            @ np.array([velocity[0], velocity[1], 0.0])
            * self.effects["exposure_s"]
            / 2.0
        )
        centre = model.bounding_centre
        local = np.concatenate([model.vertices, shadow, [centre - blur_shift, centre + blur_shift]])
        points: np.ndarray = local @ T_camera_robot[:3, :3].T + T_camera_robot[:3, 3]
        return points

    def _project(
        self,
        robot: SceneRobot,
        T_camera_robot: np.ndarray,
        all_pixels: np.ndarray,
        all_depth: np.ndarray,
    ) -> _Projected:
        model = robot.model
        count = len(model.vertices)
        pixels, depth = all_pixels[:count], all_depth[:count]
        rotation, translation = T_camera_robot[:3, :3], T_camera_robot[:3, 3]
        normals = model.face_normals @ rotation.T
        offsets = np.einsum("fj,fj->f", normals, model.face_points @ rotation.T + translation)
        in_front = depth > _NEAR_M
        corners = pixels[model.face_vertex_table]  # (F, K, 2)
        rolled = np.roll(corners, -1, axis=1)
        area = 0.5 * np.abs(
            (corners[..., 0] * rolled[..., 1] - rolled[..., 0] * corners[..., 1]).sum(axis=1)
        )
        # Faces seen edge-on cover no pixel centre; skipping them saves a third of the draw calls.
        front = (
            (offsets < 0)
            & in_front[model.face_vertex_table].all(axis=1)
            & (area > _MIN_FACE_AREA_PX)
        )
        box = None
        if in_front.any():
            low = np.floor(np.nanmin(pixels[in_front], axis=0)).astype(int) - 2
            high = np.ceil(np.nanmax(pixels[in_front], axis=0)).astype(int) + 3
            low, high = (
                np.maximum(low, 0),
                np.minimum(high, [self.camera.width, self.camera.height]),
            )
            box = (
                (int(low[0]), int(low[1]), int(high[0]), int(high[1]))
                if np.all(high > low)
                else None
            )
        pixels16 = np.round(np.nan_to_num(pixels, nan=-1e4).clip(-1e5, 1e5) * (1 << _SHIFT)).astype(
            np.int32
        )
        extra_ok = bool(np.all(all_depth[count:] > _NEAR_M))
        outline = slice(count, len(all_pixels) - 2)
        scale = float(self.camera.K[0, 0] / np.mean(all_depth[outline]))
        return _Projected(
            robot,
            pixels16,
            pixels,
            front,
            normals,
            offsets,
            box,
            all_pixels[outline] if extra_ok else None,
            all_pixels[-2:] if extra_ok else None,
            scale,
        )

    def _robot_order(self, robots: Sequence[SceneRobot]) -> list[int]:
        """Back-to-front robot order from separating planes between their bounding boxes."""
        if len(robots) < 2:
            return list(range(len(robots)))
        corners, normals, offsets = [], [], []
        for robot in robots:
            rotation, translation = robot.T_world_robot[:3, :3], robot.T_world_robot[:3, 3]
            lo, hi = robot.model.bounds
            corners.append(robot.model.box_corners() @ rotation.T + translation)
            world_normals = _BOX_FACE_NORMALS @ rotation.T
            local_offsets = np.array([-lo[0], hi[0], -lo[1], hi[1], -lo[2], hi[2]])
            normals.append(world_normals)
            offsets.append(local_offsets + world_normals @ translation)
        planes: SeparatingPlanes = find_separating_planes(
            np.array(corners), np.array(normals), np.array(offsets), *all_pairs(len(robots))
        )
        eye = self.camera.centre_world
        distances = np.linalg.norm(np.array(corners).mean(axis=1) - eye, axis=1)
        return drawing_order(planes, len(robots), eye, distances)

    # ------------------------------------------------------------------ drawing
    def _draw_shadows(self, image: np.ndarray, projected: list[_Projected]) -> None:
        """A dark, blurred footprint under each robot (box blur twice: nearly Gaussian, much
        cheaper)."""
        strength = self.effects["shadow_strength"]
        if strength <= 0:
            return
        for item in projected:
            if item.box is None or item.shadow_pixels is None:
                continue
            blur = max(3, int(_SHADOW_SOFTNESS_M * item.pixels_per_metre) | 1)
            low = np.maximum(np.floor(item.shadow_pixels.min(axis=0)).astype(int) - blur, 0)
            high = np.minimum(
                np.ceil(item.shadow_pixels.max(axis=0)).astype(int) + blur + 1,
                [self.camera.width, self.camera.height],
            )
            if np.any(high <= low):
                continue
            mask = np.zeros((int(high[1] - low[1]), int(high[0] - low[0])), np.uint8)
            outline = np.round((item.shadow_pixels - low) * (1 << _SHIFT)).astype(np.int32)
            cv2.fillConvexPoly(mask, outline, int(255 * strength), cv2.LINE_8, _SHIFT)
            soft = cv2.blur(cv2.blur(mask, (blur, blur)), (blur, blur))
            factor = cv2.cvtColor(255 - soft, cv2.COLOR_GRAY2BGR)
            region = image[low[1] : high[1], low[0] : high[0]]
            cv2.multiply(region, factor, dst=region, scale=1.0 / 255.0)

    def _draw_robot(
        self,
        image: np.ndarray,
        item: _Projected,
        gain: float,
        face_ids: np.ndarray | None,
        first_face: int,
        mask: np.ndarray,
    ) -> None:
        model, pose = item.robot.model, item.robot.T_world_robot
        shade = self.lighting.shade(model.face_normals @ pose[:3, :3].T) * gain
        colours = np.clip(model.face_rgb * shade[:, None], 0, 255).tolist()
        eye_robot = (np.linalg.inv(pose) @ np.append(self.camera.centre_world, 1.0))[:3]
        kernel = self._blur_kernel(item)
        front, line_type = item.front.tolist(), self._line_type
        for part in self._part_order(model, eye_robot):
            for face in model.part_faces[part].tolist():
                if not front[face]:
                    continue
                polygon = item.pixels16[model.face_vertices[face]]
                cv2.fillConvexPoly(image, polygon, colours[face], line_type, _SHIFT)
                if face_ids is not None:
                    cv2.fillConvexPoly(face_ids, polygon, first_face + face, cv2.LINE_8, _SHIFT)
        if kernel is not None and item.box is not None:
            visible = item.pixels16[np.isfinite(item.pixels).all(axis=1)]
            cv2.fillConvexPoly(mask, cv2.convexHull(visible), 255, cv2.LINE_8, _SHIFT)
            x0, y0, x1, y1 = item.box
            pad = kernel.shape[0]
            box = (
                max(x0 - pad, 0),
                max(y0 - pad, 0),
                min(x1 + pad, image.shape[1]),
                min(y1 + pad, image.shape[0]),
            )
            blur_region(image, mask, box, kernel)
            mask[box[1] : box[3], box[0] : box[2]] = 0

    def _part_order(self, model: RobotModel, eye_robot: np.ndarray) -> list[int]:
        """Back-to-front part order; it only changes when the eye crosses a separating plane."""
        sides = model.separating.normals @ eye_robot > model.separating.offsets
        key = (model.name, np.packbits(sides).tobytes())
        order = self._part_orders.get(key)
        if order is None:
            # Tie-break on a fixed priority (lower parts first), not on the eye distance, so the
            # order is a function of `key` alone and the cache cannot make frames depend on render
            # history.
            order = drawing_order(
                model.separating, len(model.part_faces), eye_robot, -model.part_centres[:, 2]
            )
            if len(self._part_orders) < 4096:
                self._part_orders[key] = order
        return order

    def _blur_kernel(self, item: _Projected) -> np.ndarray | None:
        """Blur along the image motion of the robot centre during the exposure."""
        if item.blur_pixels is None or self.effects["exposure_s"] <= 0:
            return None
        pixels = item.blur_pixels
        return line_kernel(pixels[1] - pixels[0])

    def _depth(
        self,
        face_ids: np.ndarray,
        planes: list[tuple[int, _Projected]],
        frame_rng: np.random.Generator,
    ) -> np.ndarray:
        depth = self.floor.depth_m.copy()
        if planes:
            normals = np.concatenate([item.normals_camera for _, item in planes])
            offsets = np.concatenate([item.plane_offsets for _, item in planes])
            covered = face_ids >= 0
            ids = face_ids[covered]
            rays = self.rays[covered]
            n = normals[ids]
            depth[covered] = offsets[ids] / (n[:, 0] * rays[:, 0] + n[:, 1] * rays[:, 1] + n[:, 2])
        assert self.depth_sensor is not None
        return self.depth_sensor.apply(depth, frame_rng)
