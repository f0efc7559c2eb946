"""Head decoding against a hand-built output tensor, and the torch twin used in training."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from fleetsight.detector.network.decode import decode
from fleetsight.detector.network.layout import HeadLayout, anchor_points
from fleetsight.detector.train.losses import decode_torch

LAYOUT = HeadLayout(num_classes=2, num_keypoints=3, embedding_dim=4)


def _softplus_inverse(y: float) -> float:
    return math.log(math.expm1(y))


def _logit(p: float) -> float:
    return math.log(p / (1 - p))


def _hand_built() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """3 anchors; anchor 1 (centre (20, 12), stride 8) holds a class-1 robot; the others ~0."""
    anchors = np.array([[4.0, 4.0], [20.0, 12.0], [16.0, 16.0]], np.float32)
    strides = np.array([8.0, 8.0, 32.0], np.float32)
    raw = np.full((3, LAYOUT.channels), 0.0, np.float32)
    raw[:, LAYOUT.classes] = -10.0
    row = raw[1]
    # Box: left 16 px, top 8 px, right 24 px, bottom 4 px -> distances / stride through softplus.
    row[LAYOUT.box] = [_softplus_inverse(d / 8.0) for d in (16.0, 8.0, 24.0, 4.0)]
    row[LAYOUT.classes] = [-3.0, _logit(0.9)]
    # Keypoints: offsets (in strides) (+1, -0.5), (0, 0), (-2, 1.25); visibility 0.8, 0.5, 0.1.
    row[LAYOUT.keypoints] = [1.0, -0.5, _logit(0.8), 0.0, 0.0, 0.0, -2.0, 1.25, _logit(0.1)]
    row[LAYOUT.embedding] = [3.0, 0.0, 4.0, 0.0]
    return raw, anchors, strides


def test_layout_slices_tile_the_channels():
    assert (LAYOUT.box, LAYOUT.classes, LAYOUT.keypoints, LAYOUT.embedding) == (
        slice(0, 4),
        slice(4, 6),
        slice(6, 15),
        slice(15, 19),
    )
    assert LAYOUT.channels == 19


def test_decode_hand_built_tensor():
    raw, anchors, strides = _hand_built()
    candidates = decode(raw, LAYOUT, anchors, strides, score_threshold=0.5)
    assert len(candidates) == 1
    assert candidates.class_ids.tolist() == [1]
    assert candidates.scores.tolist() == pytest.approx([0.9], abs=1e-6)
    assert candidates.boxes_xyxy == pytest.approx(np.array([[4.0, 4.0, 44.0, 16.0]]), abs=1e-4)
    assert candidates.keypoints[0] == pytest.approx(
        np.array([[28.0, 8.0, 0.8], [20.0, 12.0, 0.5], [4.0, 22.0, 0.1]]), abs=1e-4
    )
    assert candidates.embeddings[0].tolist() == pytest.approx([0.6, 0.0, 0.8, 0.0], abs=1e-6)


def test_threshold_keeps_everything_at_zero():
    raw, anchors, strides = _hand_built()
    assert len(decode(raw, LAYOUT, anchors, strides, score_threshold=0.0)) == 3


def test_torch_twin_matches_numpy():
    raw, anchors, strides = _hand_built()
    twin = decode_torch(
        torch.from_numpy(raw)[None], LAYOUT, torch.from_numpy(anchors), torch.from_numpy(strides)
    )
    candidates = decode(raw, LAYOUT, anchors, strides, score_threshold=0.0)
    assert twin.boxes[0].numpy() == pytest.approx(candidates.boxes_xyxy, abs=1e-4)
    assert twin.keypoints[0].numpy() == pytest.approx(candidates.keypoints[..., :2], abs=1e-4)
    assert torch.sigmoid(twin.visibility_logits[0]).numpy() == pytest.approx(
        candidates.keypoints[..., 2], abs=1e-5
    )
    assert twin.embeddings[0].numpy() == pytest.approx(candidates.embeddings, abs=1e-5)


def test_wrong_shape_is_refused():
    raw, anchors, strides = _hand_built()
    with pytest.raises(ValueError, match="does not match"):
        decode(raw[:, :-1], LAYOUT, anchors, strides, 0.5)


@pytest.mark.parametrize(
    "height, width, count",
    [(256, 320, 40 * 32 + 20 * 16 + 10 * 8), (288, 384, 48 * 36 + 24 * 18 + 12 * 9)],
)
def test_anchor_points_order_and_count(height, width, count):
    centres, steps = anchor_points(height, width)
    assert centres.shape == (count, 2) and steps.shape == (count,)
    assert centres[0].tolist() == [4.0, 4.0] and centres[1].tolist() == [12.0, 4.0]  # row-major
    first_16 = int(np.argmax(steps == 16))
    assert centres[first_16].tolist() == [8.0, 8.0] and steps[-1] == 32.0


@pytest.mark.parametrize("height, width", [(250, 320), (0, 320), (256, 100)])
def test_input_sizes_must_be_multiples_of_32(height, width):
    with pytest.raises(ValueError, match="multiples of 32"):
        anchor_points(height, width)
