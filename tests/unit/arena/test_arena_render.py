"""Arena rendering: determinism, shapes, depth, config strictness, seeds, benchmark."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from pydantic import ValidationError

from fleetsight.arena.benchmark import benchmark_renderer
from fleetsight.arena.scene import Arena
from fleetsight.arena.seeds import (
    EVALUATION_SEED_START,
    SeedSplitError,
    require_evaluation_seed,
    require_training_seed,
)
from fleetsight.arena.settings import ArenaConfig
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


def test_full_hd_preset_without_depth():
    config = {
        "camera": {"preset": "d435i_1920x1080", "height_m": 2.5, "tilt_deg": 30},
        "motion": {"robots": 2},
    }
    image, depth, truth = Arena.from_config(config).render(0)
    assert image.shape == (1080, 1920, 3) and depth is None
    assert truth.camera.width == 1920 and truth.camera.K[0, 0] == 1380.0


def _frame_at_jpeg_quality(quality: int | None) -> np.ndarray:
    config = {"seed": 3, "motion": {"robots": 3}, "render": {"effects": {"jpeg_quality": quality}}}
    return Arena.from_config(config).render(4)[0]


def test_jpeg_quality_sets_how_much_of_the_frame_survives():
    """Lower quality: further from the raw frame, and less detail left (a lossless PNG of the
    result shrinks), in order."""
    raw = _frame_at_jpeg_quality(None)
    errors, detail = [], []
    for quality in (95, 60, 25, 10):
        image = _frame_at_jpeg_quality(quality)
        assert image.shape == raw.shape and image.dtype == np.uint8
        errors.append(float(np.abs(image.astype(np.int16) - raw).mean()))
        detail.append(len(cv2.imencode(".png", image)[1]))
    assert 0 < errors[0] < errors[1] < errors[2] < errors[3]
    assert len(cv2.imencode(".png", raw)[1]) > detail[0] > detail[1] > detail[2] > detail[3]
    assert np.array_equal(_frame_at_jpeg_quality(None), raw)  # no JPEG: the raw frame, exactly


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
    truth = arena.truth(2)
    data = json.loads(json.dumps(truth.to_dict()))
    assert (data["frame_index"], data["time_s"]) == (2, pytest.approx(2 / 30))
    assert data["camera"] == truth.camera.to_dict()
    assert [r["robot_id"] for r in data["robots"]] == [1, 2, 3, 4, 5]
    for sent, robot in zip(data["robots"], truth.robots, strict=True):
        assert (sent["class_id"], sent["class_name"]) == (robot.class_id, robot.class_name)
        np.testing.assert_allclose(sent["T_world_robot"], robot.T_world_robot)
        np.testing.assert_allclose(sent["T_camera_robot"], robot.T_camera_robot)
        np.testing.assert_allclose(
            sent["keypoints_px"], np.nan_to_num(robot.keypoints_px, nan=-1.0)
        )
        assert sent["visibility"] == robot.visibility.tolist() and len(sent["visibility"]) == 22


def test_benchmark_reports_runs():
    runs = benchmark_renderer(frames=("640x480",), robots=(2,), seconds=0.05)
    assert len(runs) == 1
    run = runs[0]
    assert set(run) == {"frame", "robots", "fps", "render_only_fps", "frames"}
    assert (run["frame"], run["robots"]) == ("640x480", 2)
    assert run["frames"] >= 5  # the bench's minimum, whatever the time budget
    # The image alone is part of each frame's work: never slower than the whole frame.
    assert 0 < run["fps"] <= run["render_only_fps"]
