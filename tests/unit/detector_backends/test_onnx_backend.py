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
    assert (
        actual.shape
        == expected.shape
        == (2, expected.shape[1], torch_backend.metadata.network.layout.channels)
    )
    assert np.abs(actual - expected).max() < 1e-3


def test_torch_and_onnx_detections_agree(tiny_weights, tiny_onnx):
    # A low threshold so the random network yields candidates to compare.
    params = DetectorParams(
        candidate_score_threshold=0.0,
        max_candidates=20,
        soft_nms=SoftNmsParams(score_threshold=0.0),
    )
    frame = np.random.default_rng(1).integers(0, 255, (120, 160, 3), dtype=np.uint8)
    from_torch = Detector(TorchBackend(tiny_weights, threads=1), params).detect([frame])[0]
    from_onnx = Detector(OnnxBackend(tiny_onnx, threads=1), params).detect([frame])[0]
    assert len(from_torch) == len(from_onnx) > 0
    for a, b in zip(from_torch, from_onnx, strict=True):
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


def test_without_head_keypoints_both_backends_zero_those_channels_and_keep_the_rest(
    tiny_weights, tiny_onnx
):
    torch_backend, onnx_backend = (
        TorchBackend(tiny_weights, threads=1),
        OnnxBackend(tiny_onnx, threads=1),
    )
    layout = torch_backend.metadata.network.layout
    batch = np.random.default_rng(2).random((1, 3, *torch_backend.input_size), dtype=np.float32)
    full = onnx_backend.forward(batch)
    assert (
        torch_backend.set_head_keypoints(False) is False
        and onnx_backend.set_head_keypoints(False) is False
    )
    for backend in (torch_backend, onnx_backend):
        lean = backend.forward(batch)
        assert np.all(lean[..., layout.keypoints] == 0.0)
        others = np.r_[0 : layout.keypoints.start, layout.keypoints.stop : layout.channels]
        assert np.abs(lean[..., others] - full[..., others]).max() < 1e-3
    # The lean session holds the graph without the keypoint branch (fewer convolutions), not a
    # masked copy.
    onnx_backend.set_head_keypoints(True)
    assert np.abs(onnx_backend.forward(batch) - full).max() == 0.0


def test_the_onnx_backend_runs_only_the_subgraph_of_the_output_it_needs(tiny_onnx):
    from fleetsight.detector.backends.onnx_backend import (
        LEAN_OUTPUT_NAME,
        OUTPUT_NAME,
        single_output_graph,
    )

    exported = onnx.load(str(tiny_onnx))
    assert [o.name for o in exported.graph.output] == [OUTPUT_NAME, LEAN_OUTPUT_NAME]
    convolutions = {
        name: sum(
            node.op_type == "Conv"
            for node in onnx.load_from_string(single_output_graph(tiny_onnx, name)).graph.node
        )
        for name in (OUTPUT_NAME, LEAN_OUTPUT_NAME)
    }
    total = sum(node.op_type == "Conv" for node in exported.graph.node)
    # The keypoint branch is 3 convolutions on each of the 3 levels; the full export holds both
    # heads.
    assert convolutions[OUTPUT_NAME] - convolutions[LEAN_OUTPUT_NAME] == 9
    assert total > convolutions[OUTPUT_NAME]


def test_an_export_without_the_lean_output_still_loads_and_computes_head_keypoints(
    tiny_onnx, tmp_path
):
    from fleetsight.detector.backends.onnx_backend import OUTPUT_NAME, single_output_graph

    old_style = tmp_path / "old.onnx"
    old_style.write_bytes(single_output_graph(tiny_onnx, OUTPUT_NAME))
    backend = OnnxBackend(old_style, threads=1)
    assert backend.set_head_keypoints(False) is True  # it cannot skip them, and says so
    batch = np.random.default_rng(3).random((1, 3, *backend.input_size), dtype=np.float32)
    assert (
        np.abs(backend.forward(batch) - OnnxBackend(tiny_onnx, threads=1).forward(batch)).max()
        == 0.0
    )


def test_onnx_sessions_sleep_between_runs_unless_told_to_spin(tiny_onnx):
    from fleetsight.detector.backends.onnx_backend import open_onnx_session

    def spinning(session) -> str:
        try:
            return session.get_session_options().get_session_config_entry(
                "session.intra_op.allow_spinning"
            )
        except RuntimeError:  # no entry: ONNX Runtime's default applies
            return "default (spins)"

    assert spinning(open_onnx_session(tiny_onnx, 2)) == "0"
    assert spinning(OnnxBackend(tiny_onnx, threads=2).session) == "0"
    assert spinning(open_onnx_session(tiny_onnx, 2, thread_spinning=True)) == "default (spins)"
