"""The interface every camera source implements; the camera service knows nothing else."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class CapturedFrame:
    """One image and when it was taken."""

    image: np.ndarray
    """(H, W, 3) uint8 BGR."""
    capture_ns: int
    """Wall clock at mid-exposure where the source knows it, else at read time."""


class FrameSource(ABC):
    """Opens in ``open()``, yields frames from ``read()`` until it returns None (end)."""

    @abstractmethod
    def open(self) -> None:
        """Raise SourceError with the reason if the source cannot be opened."""

    @abstractmethod
    def read(self) -> CapturedFrame | None:
        """The next frame, or None when a finite source has ended."""

    def close(self) -> None:  # noqa: B027 - optional for sources that hold nothing
        """Release the device or file."""
