"""The interface every camera source implements; the camera service knows nothing else."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from fleetsight.proto.messages import GroundTruthSet


@dataclass(frozen=True)
class CapturedFrame:
    """One image and when it was taken."""

    image: np.ndarray
    """(H, W, 3) uint8 BGR."""
    capture_ns: int
    """Wall clock at mid-exposure where the source knows it, else at read time."""
    depth_m: np.ndarray | None = None
    """(H, W) float32 metres aligned with the image, where the source has depth (0: no reading)."""
    truth: GroundTruthSet | None = None
    """Simulated sources only: the frame's ground truth, for the benchmarks and the dashboard."""


class FrameSource(ABC):
    """Opens in ``open()``, yields frames from ``read()`` until it returns None (end)."""

    @abstractmethod
    def open(self) -> None:
        """Raise SourceError with the reason if the source cannot be opened."""

    @abstractmethod
    def read(self) -> CapturedFrame | None:
        """The next frame, or None when a finite source has ended. SourceError if it failed."""

    @property
    @abstractmethod
    def fps(self) -> float:
        """The frame rate the service should hold (known after open())."""

    def close(self) -> None:  # noqa: B027 - optional for sources that hold nothing
        """Release the device or file."""
