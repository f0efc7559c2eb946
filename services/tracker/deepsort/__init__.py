"""Adapted DeepSORT (YolPnP-FT, Algorithm 2): Kalman filter, Mahalanobis/cosine cascade, proximity
stage."""

from .bookkeeping import FrameClock, FrameRejected, InputCounters, TrackIdAllocator
from .observation import InvalidObservation, Observation, build_observations
from .settings import NAME, DeepSortSettings, ImageSpaceSettings, WorldSpaceSettings
from .tracker import DeepSortTracker, StepResult, TrackerState

__all__ = [
    "NAME",
    "DeepSortSettings",
    "DeepSortTracker",
    "FrameClock",
    "FrameRejected",
    "ImageSpaceSettings",
    "InputCounters",
    "InvalidObservation",
    "Observation",
    "StepResult",
    "TrackIdAllocator",
    "TrackerState",
    "WorldSpaceSettings",
    "build_observations",
]
