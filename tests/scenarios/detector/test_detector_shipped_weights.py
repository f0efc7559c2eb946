"""The shipped weights (keypoint network + refiner) on freshly rendered evaluation-seed frames (a
seed training never uses).

FLEETSIGHT_DETECTOR_WEIGHTS / FLEETSIGHT_REFINER_WEIGHTS may point the test at other weights files
(e.g. checkpoint exports).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import torch

from fleetsight.arena.scene import Arena
from fleetsight.arena.seeds import require_evaluation_seed
from fleetsight.common.errors import InvalidMessage
from fleetsight.detector.backends.detector import Detector
from fleetsight.detector.backends.torch_backend import TorchBackend
from fleetsight.detector.model_file import save_model_file
from fleetsight.detector.model_metadata import DEFAULT_WEIGHTS_PATH, metadata_for_registry
from fleetsight.detector.network.model import KeypointNet
from fleetsight.detector.refiner.metadata import DEFAULT_REFINER_PATH, refiner_metadata
from fleetsight.detector.refiner.model_file import save_refiner_file
from fleetsight.detector.refiner.network import RefinerNet
from fleetsight.detector.refiner.refine import KeypointRefiner
from fleetsight.detector.train.validation import score_frame
from fleetsight.robots.registry import load_registry

WEIGHTS = Path(os.environ.get("FLEETSIGHT_DETECTOR_WEIGHTS", DEFAULT_WEIGHTS_PATH))
REFINER = Path(os.environ.get("FLEETSIGHT_REFINER_WEIGHTS", DEFAULT_REFINER_PATH))
EVALUATION_SEED = 10_007
# Recall over robots with at least 4 keypoints in the frame (slivers at the border are not
# required, as in `eval detector`); the keypoint error is the mean over visible keypoints of the
# matched robots, which the issue wants below 3 px. Random weights fail both (companion tests).
MIN_RECALL = 0.8
MAX_MEAN_KEYPOINT_ERROR_PX = 3.0


@pytest.fixture(scope="module")
def frames() -> list[tuple[np.ndarray, object]]:
    arena = Arena.from_config(
        {
            "seed": require_evaluation_seed(EVALUATION_SEED),
            "motion": {"robots": 5},
            "camera": {"height_m": 1.5},
        }
    )
    return [arena.render(index)[::2] for index in (0, 60)]


@pytest.fixture(scope="module")
def shipped() -> Detector:
    assert WEIGHTS.is_file() and REFINER.is_file(), f"shipped weights missing: {WEIGHTS}, {REFINER}"
    return Detector(TorchBackend(WEIGHTS), refiner=KeypointRefiner.from_file(REFINER))


def _accuracy(detector: Detector, frames) -> tuple[float, float]:
    scores = [score_frame(detector.detect([image])[0], truth) for image, truth in frames]
    recall = sum(s.matched for s in scores) / sum(s.robots for s in scores)
    errors = [e for s in scores for e in s.keypoint_errors_px]
    return recall, float(np.mean(errors)) if errors else float("inf")


def test_shipped_weights_find_the_robots_and_their_keypoints(shipped, frames):
    recall, keypoint_error = _accuracy(shipped, frames)
    assert recall >= MIN_RECALL, f"recall {recall:.2f} < {MIN_RECALL}"
    assert keypoint_error < MAX_MEAN_KEYPOINT_ERROR_PX, (
        f"mean visible-keypoint error {keypoint_error:.2f} px"
    )


def _passes(detector: Detector, frames) -> bool:
    recall, keypoint_error = _accuracy(detector, frames)
    return recall >= MIN_RECALL and keypoint_error < MAX_MEAN_KEYPOINT_ERROR_PX


def test_the_accuracy_check_fails_for_a_random_keypoint_network(tmp_path, frames):
    registry = load_registry()
    reference = TorchBackend(WEIGHTS)
    spec = reference.metadata.network
    torch.manual_seed(1)
    path = save_model_file(
        tmp_path / "random.pt",
        KeypointNet(spec),
        metadata_for_registry(registry, *reference.input_size, spec),
    )
    assert not _passes(
        Detector(TorchBackend(path), refiner=KeypointRefiner.from_file(REFINER)), frames
    )


def test_the_accuracy_check_fails_for_a_random_refiner(tmp_path, frames):
    registry = load_registry()
    spec = KeypointRefiner.from_file(REFINER).spec
    torch.manual_seed(2)
    path = save_refiner_file(
        tmp_path / "random_refiner.pt", RefinerNet(spec), refiner_metadata(registry, spec)
    )
    assert not _passes(
        Detector(TorchBackend(WEIGHTS), refiner=KeypointRefiner.from_file(path)), frames
    )


def test_detections_follow_the_wire_contract(shipped, frames):
    image, _ = frames[0]
    detections = shipped.detect([image, image[:240, :320].copy()])
    assert len(detections) == 2 and detections[0]
    names = load_registry().class_names
    for detection in detections[0]:
        assert detection.class_name == names[detection.class_id]
        assert len(detection.keypoints) == 22 and all(
            0.0 <= k[2] <= 1.0 for k in detection.keypoints
        )
        assert (
            np.linalg.norm(detection.embedding) == pytest.approx(1.0, abs=1e-4)
            and len(detection.embedding) == 64
        )
        x1, y1, x2, y2 = detection.box_xyxy
        assert 0 <= x1 <= x2 <= 640 and 0 <= y1 <= y2 <= 480
    assert [d.score for d in detections[0]] == sorted(
        (d.score for d in detections[0]), reverse=True
    )


@pytest.mark.parametrize(
    "bad",
    [
        np.zeros((480, 640), np.uint8),
        np.zeros((480, 640, 3), np.float32),
        np.zeros((0, 640, 3), np.uint8),
        "not an image",
    ],
)
def test_bad_frames_are_rejected_with_a_reason(shipped, bad):
    with pytest.raises(InvalidMessage, match="bad_frame: frame 0: expected"):
        shipped.detect([bad])


def test_no_frames_no_work(shipped):
    assert shipped.detect([]) == []
