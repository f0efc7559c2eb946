"""Arena rendering: determinism, shapes, depth, config strictness, seeds, benchmark."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from fleetsight.arena import (
    EVALUATION_SEED_START,
    Arena,
    ArenaConfig,
    SeedSplitError,
    require_evaluation_seed,
    require_training_seed,
)
from fleetsight.arena.benchmark import benchmark_renderer
from fleetsight.common.errors import FleetSightError


@pytest.fixture(scope="module")
def arena():
    return Arena.from_config({"seed": 7, "render": {"depth": {"enabled": True}}})


def test_defaults():
    config = ArenaConfig()
    assert (config.motion.robots, config.motion.mode, config.camera.height_m, config.fps) == (
        5,
        "formation",
        1.5,
        30.0,
    )
    assert config.camera.preset == "d435i_640x480"


def test_render_outputs(arena):
    image, depth, truth = arena.render(5)
    assert image.shape == (480, 640, 3) and image.dtype == np.uint8
    assert depth is not None and depth.shape == (480, 640) and depth.dtype == np.float32
    assert 1.0 < np.median(depth[depth > 0]) < 1.6  # mostly floor, 1.5 m away
    assert len(truth.robots) == 5 and truth.frame_index == 5
    assert any(r.in_view for r in truth.robots)


def test_same_seed_same_frames_in_any_order(arena):
    twin = Arena.from_config({"seed": 7, "render": {"depth": {"enabled": True}}})
    later_first = twin.render(9)
    image, depth, _ = arena.render(3)
    image_twin, depth_twin, _ = twin.render(3)
    assert np.array_equal(image, image_twin) and np.array_equal(depth, depth_twin)
    assert np.array_equal(arena.render(9)[0], later_first[0])
    other = Arena.from_config({"seed": 8}).render(3)[0]
    assert not np.array_equal(image, other)


def test_jpeg_and_full_hd():
    config = {
        "camera": {"preset": "d435i_1920x1080", "height_m": 2.5, "tilt_deg": 30},
        "motion": {"robots": 2},
        "render": {"effects": {"jpeg_quality": 60}},
    }
    image, depth, truth = Arena.from_config(config).render(0)
    assert image.shape == (1080, 1920, 3) and depth is None


def test_unknown_config_keys_are_rejected():
    with pytest.raises(ValidationError):
        ArenaConfig.model_validate({"camera": {"hieght_m": 1.0}})
    with pytest.raises(ValidationError):
        ArenaConfig.model_validate({"motion": {"robots": 21}})


def test_seed_split():
    assert require_training_seed(EVALUATION_SEED_START - 1) == 9999
    with pytest.raises(SeedSplitError) as raised:
        require_training_seed(EVALUATION_SEED_START)
    assert isinstance(raised.value, FleetSightError) and isinstance(raised.value, ValueError)
    assert require_evaluation_seed(12345) == 12345
    with pytest.raises(SeedSplitError):
        require_evaluation_seed(3)


def test_truth_is_json_ready(arena):
    import json

    data = arena.truth(2).to_dict()
    assert json.loads(json.dumps(data))["robots"][0]["robot_id"] == 1


def test_benchmark_reports_runs():
    runs = benchmark_renderer(frames=("640x480",), robots=(2,), seconds=0.05)
    assert runs[0]["frame"] == "640x480" and runs[0]["robots"] == 2 and runs[0]["fps"] > 0
