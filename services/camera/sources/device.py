"""Live cameras: a V4L2 device index or an RTSP/HTTP stream through OpenCV, and RealSense."""

from __future__ import annotations

import importlib
import time

import cv2
import numpy as np

from fleetsight.common.errors import SourceError

from .base import CapturedFrame, FrameSource
from .files import _as_bgr
from .settings import DeviceSourceSettings, RealSenseSourceSettings

_OPEN_TIMEOUT_MS = 5000


class DeviceSource(FrameSource):
    def __init__(self, settings: DeviceSourceSettings) -> None:
        self.settings = settings
        self._capture: cv2.VideoCapture | None = None

    def open(self) -> None:
        device = self.settings.device
        if isinstance(device, str) and device.isdigit():
            device = int(device)
        if isinstance(device, str) and device.split("://", 1)[0] not in ("rtsp", "http", "https"):
            raise SourceError(
                f"device source: {device!r} is neither a device index nor an rtsp/http URL"
            )
        parameters = [
            cv2.CAP_PROP_OPEN_TIMEOUT_MSEC,
            _OPEN_TIMEOUT_MS,
            cv2.CAP_PROP_READ_TIMEOUT_MSEC,
            _OPEN_TIMEOUT_MS,
        ]
        capture = cv2.VideoCapture(device, cv2.CAP_ANY, parameters)
        if not capture.isOpened():
            raise SourceError(
                f"device source: cannot open {device!r} (no such camera, busy, or unreachable)"
            )
        if self.settings.width:
            capture.set(cv2.CAP_PROP_FRAME_WIDTH, self.settings.width)
        if self.settings.height:
            capture.set(cv2.CAP_PROP_FRAME_HEIGHT, self.settings.height)
        capture.set(cv2.CAP_PROP_FPS, self.settings.fps)
        self._capture = capture

    @property
    def fps(self) -> float:
        return self.settings.fps

    def read(self) -> CapturedFrame | None:
        if self._capture is None:
            raise SourceError("device source read before open()")
        ok, image = self._capture.read()
        capture_ns = time.time_ns()
        if not ok or image is None:
            raise SourceError(f"device source: {self.settings.device!r} stopped delivering frames")
        return CapturedFrame(image=_as_bgr(image), capture_ns=capture_ns)

    def close(self) -> None:
        if self._capture is not None:
            self._capture.release()


class RealSenseSource(FrameSource):
    """Colour plus depth aligned to it, via pyrealsense2 (optional: Intel's package, not among
    FleetSight's dependencies; `pip install pyrealsense2` into the same environment)."""

    def __init__(self, settings: RealSenseSourceSettings) -> None:
        self.settings = settings
        self._pipeline = None
        self._align = None
        self._depth_scale = 0.001

    def open(self) -> None:
        try:
            # Optional (only labs with a RealSense install it) and untyped: imported by name.
            rs = importlib.import_module("pyrealsense2")
        except ImportError as error:
            raise SourceError(
                "realsense source needs Intel's pyrealsense2 package, which is not installed: "
                "`pip install pyrealsense2` in the environment FleetSight runs in (make's: "
                "`.venv/bin/pip install pyrealsense2`)"
            ) from error
        config = rs.config()
        if self.settings.serial:
            config.enable_device(self.settings.serial)
        s = self.settings
        config.enable_stream(rs.stream.color, s.width, s.height, rs.format.bgr8, s.fps)
        if s.depth:
            config.enable_stream(rs.stream.depth, s.width, s.height, rs.format.z16, s.fps)
        pipeline = rs.pipeline()
        try:
            profile = pipeline.start(config)
        except RuntimeError as error:
            raise SourceError(f"realsense source: cannot start the camera: {error}") from error
        if s.depth:
            self._depth_scale = profile.get_device().first_depth_sensor().get_depth_scale()
            self._align = rs.align(rs.stream.color)
        self._pipeline = pipeline

    @property
    def fps(self) -> float:
        return float(self.settings.fps)

    def read(self) -> CapturedFrame | None:
        if self._pipeline is None:
            raise SourceError("realsense source read before open()")
        try:
            frames = self._pipeline.wait_for_frames(timeout_ms=_OPEN_TIMEOUT_MS)
        except RuntimeError as error:
            raise SourceError(f"realsense source stopped delivering frames: {error}") from error
        if self._align is not None:
            frames = self._align.process(frames)
        colour = frames.get_color_frame()
        # The device stamps mid-exposure in milliseconds of its own clock; the wall clock at
        # arrival is what every other stage compares with.
        capture_ns = time.time_ns()
        depth = None
        if self._align is not None:
            depth = (
                np.asanyarray(frames.get_depth_frame().get_data()).astype(np.float32)
                * self._depth_scale
            )
        return CapturedFrame(
            image=np.asanyarray(colour.get_data()).copy(), capture_ns=capture_ns, depth_m=depth
        )

    def close(self) -> None:
        if self._pipeline is not None:
            self._pipeline.stop()
