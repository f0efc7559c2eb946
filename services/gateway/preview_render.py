"""One preview image: the camera's frame with the pipeline's view of it drawn on top, as a JPEG.

Drawn: the simulator's ground truth when asked (magenta boxes and keypoints), each detection's
box and keypoints (confidence above 0.3), each pose's axes (x red, y green,
z blue, 0.15 m, from its camera-frame transform), and each track's id at its box or, for world
tracks, at its projected floor point. Pillow decodes, draws and encodes (the gateway loads no
OpenCV); projection is the pinhole with OpenCV's distortion model (k1 k2 p1 p2 k3), written out
here for the same reason.
"""

from __future__ import annotations

import io

import numpy as np
from PIL import Image, ImageDraw

from fleetsight.common.calibration import CameraCalibration
from fleetsight.common.errors import FrameDecodeError
from fleetsight.common.geometry import rotation_from_quaternion
from fleetsight.proto.messages import DetectionSet, FrameHeader, GroundTruthSet, PoseSet, TrackSet

AXIS_M = 0.15
_AXES = (((255, 60, 60), 0), ((60, 220, 60), 1), ((70, 130, 255), 2))
_BOX = (255, 210, 0)
_KEYPOINT = (0, 255, 255)
_TEXT = (255, 255, 255)
_TRUTH = (255, 0, 255)
MIN_KEYPOINT_CONFIDENCE = 0.3


def decode(header: FrameHeader, payload: bytes) -> Image.Image:
    """The frame as an RGB image; FrameDecodeError when the payload is not what the header says."""
    size = (header.width, header.height)
    if header.encoding == "bgr8":
        if len(payload) != header.width * header.height * 3:
            raise FrameDecodeError(f"bgr8 payload of {len(payload)} bytes is not {size}")
        return Image.frombytes("RGB", size, payload, "raw", "BGR")
    try:
        image = Image.open(io.BytesIO(payload)).convert("RGB")
    except OSError as error:
        raise FrameDecodeError(f"JPEG payload does not decode: {error}") from None
    if image.size != size:
        raise FrameDecodeError(f"JPEG decodes to {image.size}, header says {size}")
    return image


def project_camera(calibration: CameraCalibration, points: np.ndarray) -> np.ndarray:
    """(N, 3) points in the camera frame (OpenCV axes, metres) -> (N, 2) pixels; points behind
    the camera come out NaN."""
    c = calibration
    z = points[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        x, y = points[:, 0] / z, points[:, 1] / z
    k1, k2, p1, p2, k3 = c.distortion
    r2 = x * x + y * y
    radial = 1 + k1 * r2 + k2 * r2**2 + k3 * r2**3
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    pixels = np.stack([c.fx * xd + c.cx, c.fy * yd + c.cy], axis=1)
    pixels[z <= 1e-6] = np.nan
    return pixels


def world_to_camera(calibration: CameraCalibration, points: np.ndarray) -> np.ndarray:
    """(N, 3) world points -> the camera frame."""
    rotation = rotation_from_quaternion(calibration.rotation_xyzw)  # camera axes in the world
    camera: np.ndarray = (points - np.asarray(calibration.position_m)) @ rotation
    return camera


def render(
    header: FrameHeader,
    payload: bytes,
    calibration: CameraCalibration | None,
    *,
    detections: DetectionSet | None = None,
    poses: PoseSet | None = None,
    tracks: TrackSet | None = None,
    truth: GroundTruthSet | None = None,
    quality: int = 80,
) -> bytes:
    image = decode(header, payload)
    draw = ImageDraw.Draw(image)
    if truth is not None:
        _draw_truth(draw, truth)
    if detections is not None:
        _draw_detections(draw, detections)
    if poses is not None and calibration is not None:
        _draw_axes(draw, poses, calibration)
    if tracks is not None:
        _draw_track_ids(draw, tracks, calibration)
    out = io.BytesIO()
    image.save(out, format="JPEG", quality=quality)
    return out.getvalue()


def _draw_truth(draw: ImageDraw.ImageDraw, truth: GroundTruthSet) -> None:
    """The simulator's own boxes and keypoints (magenta), under the pipeline's."""
    for robot in truth.robots:
        if robot.box_xyxy is not None:
            draw.rectangle(robot.box_xyxy, outline=_TRUTH, width=2)
        for x, y, visibility in robot.keypoints:
            if visibility >= 1:  # 0: outside the image (or behind the camera)
                draw.ellipse((x - 1, y - 1, x + 1, y + 1), outline=_TRUTH)


def _draw_detections(draw: ImageDraw.ImageDraw, detections: DetectionSet) -> None:
    for detection in detections.detections:
        draw.rectangle(detection.box_xyxy, outline=_BOX, width=2)
        for x, y, confidence in detection.keypoints:
            if confidence >= MIN_KEYPOINT_CONFIDENCE:
                draw.ellipse((x - 2, y - 2, x + 2, y + 2), fill=_KEYPOINT)


def _draw_axes(draw: ImageDraw.ImageDraw, poses: PoseSet, calibration: CameraCalibration) -> None:
    for pose in poses.poses:
        rotation = rotation_from_quaternion(pose.camera.rotation_xyzw)
        origin = np.asarray(pose.camera.translation_m)
        ends = origin + AXIS_M * rotation.T  # row i: the tip of axis i
        pixels = project_camera(calibration, np.vstack([origin, ends]))
        if not np.isfinite(pixels).all():
            continue
        start = tuple(pixels[0])
        for colour, axis in _AXES:
            draw.line([start, tuple(pixels[1 + axis])], fill=colour, width=3)


def _draw_track_ids(
    draw: ImageDraw.ImageDraw, tracks: TrackSet, calibration: CameraCalibration | None
) -> None:
    for track in tracks.tracks:
        anchor = None
        if track.box_xyxy is not None and tracks.frame_id == "image":
            anchor = (track.box_xyxy[0], track.box_xyxy[1] - 12)
        elif track.pose is not None and tracks.frame_id == "world" and calibration is not None:
            point = world_to_camera(calibration, np.asarray([track.pose.translation_m]))
            pixel = project_camera(calibration, point)[0]
            if np.isfinite(pixel).all():
                anchor = (float(pixel[0]) + 6, float(pixel[1]) + 6)
        if anchor is not None:
            draw.text(anchor, f"#{track.track_id}", fill=_TEXT)
