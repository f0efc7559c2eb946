"""The Ultralytics pose layout [1, 4 + C + 3K, N]: hand-built tensors, layout resolution, e2e."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fleetsight.common.errors import ModelError
from fleetsight.detector.backends.loading import detector_for
from fleetsight.detector.backends.ultralytics_map import (
    UltralyticsPoseMap,
    infer_layout,
    resolve_layout,
)
from fleetsight.detector.backends.ultralytics_onnx import UltralyticsOnnxBackend


def hand_built_rows(num_keypoints: int = 17) -> np.ndarray:
    """Three anchors in Ultralytics' column layout, transposed to rows (N, 4 + 1 + 3K)."""
    channels = 4 + 1 + 3 * num_keypoints
    output = np.zeros((1, channels, 3), dtype=np.float32)  # [1, channels, N] as the model emits it
    output[0, 0:4, 0] = [100.0, 50.0, 40.0, 20.0]  # cx, cy, w, h
    output[0, 4, 0] = 0.9  # class score (post-sigmoid)
    keypoints = output[0, 5:, 0].reshape(num_keypoints, 3)
    keypoints[:, 0] = 80.0 + np.arange(num_keypoints)
    keypoints[:, 1] = 40.0 + 0.5 * np.arange(num_keypoints)
    keypoints[:, 2] = 0.75
    output[0, 5:, 0] = keypoints.ravel()
    output[0, 0:5, 1] = [10.0, 10.0, 4.0, 4.0, 0.05]  # below any sensible threshold
    output[0, 0:5, 2] = [30.0, 60.0, 10.0, 30.0, 0.6]
    return output[0].T.copy()


def test_decoder_reads_boxes_scores_and_keypoints(tiny_ultralytics):
    backend = UltralyticsOnnxBackend(tiny_ultralytics)
    candidates = backend.decode(hand_built_rows(), score_threshold=0.25)
    assert len(candidates) == 2
    np.testing.assert_allclose(
        candidates.boxes_xyxy, [[80.0, 40.0, 120.0, 60.0], [25.0, 45.0, 35.0, 75.0]]
    )
    np.testing.assert_allclose(candidates.scores, [0.9, 0.6], rtol=1e-6)
    assert candidates.class_ids.tolist() == [0, 0]
    np.testing.assert_allclose(candidates.keypoints[0, :, 0], 80.0 + np.arange(17))
    np.testing.assert_allclose(candidates.keypoints[0, :, 1], 40.0 + 0.5 * np.arange(17))
    np.testing.assert_allclose(
        candidates.keypoints[0, :, 2], 0.75
    )  # in [0, 1]: read as scores, no sigmoid
    assert candidates.embeddings.shape == (2, 0)


def test_visibility_logits_are_squashed(tiny_ultralytics):
    rows = hand_built_rows()
    rows[0, 5 + 2 :: 3] = 2.0  # a logit head: values outside [0, 1]
    rows[1, 5 + 2 :: 3] = -3.0
    candidates = UltralyticsOnnxBackend(tiny_ultralytics).decode(rows, score_threshold=0.25)
    np.testing.assert_allclose(candidates.keypoints[0, :, 2], 1.0 / (1.0 + np.exp(-2.0)), rtol=1e-6)


def test_class_logits_from_the_map_file(tiny_ultralytics, tmp_path):
    map_path = tmp_path / "map.json"
    map_path.write_text(json.dumps({"class_scores": "logit"}))
    rows = hand_built_rows()
    rows[:, 4] = [0.0, -5.0, 3.0]  # logits: sigmoid 0.5, 0.0067, 0.953
    candidates = UltralyticsOnnxBackend(tiny_ultralytics, map_path).decode(
        rows, score_threshold=0.25
    )
    np.testing.assert_allclose(candidates.scores, [0.5, 1.0 / (1.0 + np.exp(-3.0))], rtol=1e-6)


@pytest.mark.parametrize("channels, classes, keypoints", [(56, 1, 17), (71, 1, 22), (29, 1, 8)])
def test_shape_alone_is_read_as_one_class(channels, classes, keypoints):
    layout = infer_layout(channels)
    assert (layout.num_classes, layout.num_keypoints, layout.keypoint_dims) == (
        classes,
        keypoints,
        3,
    )
    assert (
        layout.class_names == ("class0",)
        and layout.keypoint_names[-1] == f"keypoint{keypoints - 1}"
    )


@pytest.mark.parametrize("channels", [57, 58, 6])
def test_shapes_that_do_not_fit_one_class_need_a_map(channels):
    with pytest.raises(ModelError, match="map file"):
        infer_layout(channels)


@pytest.mark.parametrize(
    "pose_map, properties, expected",
    [
        ({"class_names": ["a", "b"]}, {}, (2, 22, 3)),  # 72 = 4 + 2 + 3 · 22
        ({}, {"names": {0: "a", 1: "b"}, "kpt_shape": [22, 3]}, (2, 22, 3)),
        ({"keypoint_names": [f"k{i}" for i in range(22)]}, {}, (2, 22, 3)),
        (
            {"keypoint_dims": 2, "class_names": [f"c{i}" for i in range(24)]},
            {},
            (24, 22, 2),
        ),  # 72 = 4 + 24 + 2 · 22
    ],
)
def test_layout_from_map_or_ultralytics_metadata(pose_map, properties, expected):
    layout = resolve_layout(72, UltralyticsPoseMap.model_validate(pose_map), properties)
    assert (layout.num_classes, layout.num_keypoints, layout.keypoint_dims) == expected


def test_layout_that_contradicts_the_tensor_is_refused():
    with pytest.raises(ModelError, match="give 73 channels, but the output has 72"):
        resolve_layout(
            72,
            UltralyticsPoseMap(
                class_names=["a", "b", "c"], keypoint_names=[f"k{i}" for i in range(22)]
            ),
            {},
        )


def test_metadata_names_and_input_size_are_read_from_the_file(tiny_ultralytics):
    backend = UltralyticsOnnxBackend(tiny_ultralytics)
    assert backend.metadata.class_names == ["robot0"]
    assert backend.layout.num_keypoints == 17 and backend.input_size == (64, 64)


def test_bare_file_needs_its_map(tiny_ultralytics_bare, tmp_path):
    with pytest.raises(ModelError, match="bare.onnx"):
        UltralyticsOnnxBackend(tiny_ultralytics_bare)  # 4 + 2 + 66 = 72 channels: not 1 class + 3K
    map_path = tmp_path / "map.json"
    map_path.write_text(json.dumps({"class_names": ["mecanum_arm", "mecanum_standard"]}))
    assert UltralyticsOnnxBackend(tiny_ultralytics_bare, map_path).layout.num_keypoints == 22


def test_end_to_end_detections_in_frame_pixels(tiny_ultralytics):
    detector = detector_for(UltralyticsOnnxBackend(tiny_ultralytics))
    frame = np.random.default_rng(2).integers(0, 255, (96, 128, 3), dtype=np.uint8)
    for detection in detector.detect([frame])[0]:
        assert detection.embedding is None and len(detection.keypoints) == 17
        assert 0.0 <= detection.box_xyxy[0] <= detection.box_xyxy[2] <= 128.0


def test_fixed_batch_export_still_takes_several_frames(tiny_ultralytics):
    backend = UltralyticsOnnxBackend(tiny_ultralytics)
    batch = np.random.default_rng(3).random((2, 3, 64, 64), dtype=np.float32)
    together = backend.forward(batch)
    assert together.shape[0] == 2
    np.testing.assert_allclose(together[1], backend.forward(batch[1:])[0], atol=1e-5)
