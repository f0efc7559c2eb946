"""Fixtures of the DeepSORT scenario tests: trackers in image and world space (the builders they
step with live in deepsort_builders.py)."""

from __future__ import annotations

import pytest

from fleetsight.tracker.deepsort.settings import DeepSortSettings
from fleetsight.tracker.deepsort.tracker import DeepSortTracker


@pytest.fixture
def image_tracker():
    def make(**settings) -> DeepSortTracker:
        return DeepSortTracker(DeepSortSettings(state_space="image", **settings))

    return make


@pytest.fixture
def world_tracker():
    def make(**settings) -> DeepSortTracker:
        return DeepSortTracker(DeepSortSettings(state_space="world", **settings))

    return make
