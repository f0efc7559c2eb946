"""ONNX export and the ONNX Runtime backend: same outputs as torch, metadata inside the file."""

from __future__ import annotations

import numpy as np
import onnx
import pytest

from fleetsight.detector.backends.detector import Detector, DetectorParams
from fleetsight.detector.backends.onnx_backend import METADATA_KEY, OnnxBackend
from fleetsight.detector.backends.torch_backend import TorchBackend
from fleetsight.detector.softnms import SoftNmsParams


def test_torch_and_onnx_raw_outputs_agree_within_1e_3(tiny_weights, tiny_onnx):
    torch_backend = TorchBackend(tiny_weights, threads=1)
    onnx_backend = OnnxBackend(tiny_onnx, threads=1)
    batch = np.random.default_rng(0).random((2, 3, *torch_backend.input_size), dtype=np.float32)
    expected, actual = torch_backend.forward(batch), onnx_backend.forward(batch)
    assert actual.shape == expected.shape == (2, expected.shape[1], torch_backend.metadata.network.layout.channels)
    assert np.abs(actual - expected).max() < 1e-3


def test_torch_and_onnx_detections_agree(tiny_weights, tiny_onnx):
    # A low threshold so the random network yields candidates to compare.
    params = DetectorParams(candidate_score_threshold=0.0, max_candidates=20,
                            soft_nms=SoftNmsParams(score_threshold=0.0))
    frame = np.random.default_rng(1).integers(0, 255, (120, 160, 3), dtype=np.uint8)
    from_torch = Detector(TorchBackend(tiny_weights, threads=1), params).detect([frame])[0]
    from_onnx = Detector(OnnxBackend(tiny_onnx, threads=1), params).detect([frame])[0]
    assert len(from_torch) == len(from_onnx) > 0
    for a, b in zip(from_torch, from_onnx):
        assert a.class_id == b.class_id
        assert np.allclose(a.box_xyxy, b.box_xyxy, atol=1e-2)
        assert np.allclose(a.keypoints, b.keypoints, atol=1e-2)


def test_export_writes_the_weights_metadata_into_the_onnx_file(tiny_weights, tiny_onnx):
    properties = {p.key: p.value for p in onnx.load(str(tiny_onnx)).metadata_props}
    assert METADATA_KEY in properties
    backend = OnnxBackend(tiny_onnx)
    assert backend.metadata == TorchBackend(tiny_weights).metadata
    assert backend.input_size == (64, 96)


def test_wrong_batch_size_is_refused_with_the_shapes(tiny_onnx):
    with pytest.raises(ValueError, match=r"does not match \(B, 3, 64, 96\)"):
        OnnxBackend(tiny_onnx).forward(np.zeros((1, 3, 32, 32), dtype=np.float32))
