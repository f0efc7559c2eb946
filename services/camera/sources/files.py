"""File sources: a video through OpenCV, or a folder of images in sorted order."""

from __future__ import annotations

import time
from pathlib import Path

import cv2
import numpy as np

from fleetsight.common.errors import SourceError

from .base import CapturedFrame, FrameSource
from .settings import ImagesSourceSettings, VideoSourceSettings

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")


class VideoSource(FrameSource):
    def __init__(self, settings: VideoSourceSettings) -> None:
        self.settings = settings
        self._capture: cv2.VideoCapture | None = None
        self._fps = settings.fps or 30.0

    def open(self) -> None:
        path = Path(self.settings.path)
        if not path.is_file():
            raise SourceError(f"video source: no such file {path}")
        capture = cv2.VideoCapture(str(path))
        if not capture.isOpened():
            raise SourceError(
                f"video source: OpenCV cannot open {path} (unsupported or corrupt file)"
            )
        self._capture = capture
        file_fps = capture.get(cv2.CAP_PROP_FPS)
        if self.settings.fps is None and file_fps and np.isfinite(file_fps) and file_fps > 0:
            self._fps = float(file_fps)

    @property
    def fps(self) -> float:
        return self._fps

    def read(self) -> CapturedFrame | None:
        if self._capture is None:
            raise SourceError("video source read before open()")
        ok, image = self._capture.read()
        if not ok and self.settings.loop:
            self._capture.set(cv2.CAP_PROP_POS_FRAMES, 0)
            ok, image = self._capture.read()
        if not ok:
            return None
        return CapturedFrame(image=_as_bgr(image), capture_ns=time.time_ns())

    def close(self) -> None:
        if self._capture is not None:
            self._capture.release()


class ImagesSource(FrameSource):
    def __init__(self, settings: ImagesSourceSettings) -> None:
        self.settings = settings
        self._paths: list[Path] = []
        self._index = 0

    def open(self) -> None:
        folder = Path(self.settings.path)
        if not folder.is_dir():
            raise SourceError(f"images source: no such folder {folder}")
        self._paths = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not self._paths:
            raise SourceError(f"images source: no images ({', '.join(IMAGE_SUFFIXES)}) in {folder}")

    @property
    def fps(self) -> float:
        return self.settings.fps

    def read(self) -> CapturedFrame | None:
        if self._index >= len(self._paths):
            if not self.settings.loop or not self._paths:
                return None
            self._index = 0
        path = self._paths[self._index]
        self._index += 1
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if image is None:
            raise SourceError(f"images source: cannot decode {path}")
        return CapturedFrame(image=image, capture_ns=time.time_ns())


def _as_bgr(image: np.ndarray) -> np.ndarray:
    """Grey or BGRA frames from odd files or drivers, as (H, W, 3) BGR."""
    if image.ndim == 2:
        return cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    if image.shape[2] == 4:
        return cv2.cvtColor(image, cv2.COLOR_BGRA2BGR)
    return image
