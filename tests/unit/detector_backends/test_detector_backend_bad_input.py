"""Bad model files and bad frames: refused with a reason, never a crash."""

from __future__ import annotations

import json

import numpy as np
import onnx
import pytest

from fleetsight.common.codec import encode_message
from fleetsight.common.errors import FrameDecodeError, InvalidMessage, ModelError
from fleetsight.common.frames import decode_frame, encode_frame
from fleetsight.detector.backends.loading import detector_for, load_backend
from fleetsight.detector.backends.onnx_backend import OnnxBackend
from fleetsight.detector.backends.ultralytics_onnx import UltralyticsOnnxBackend
from fleetsight.proto.messages import FrameHeader


def truncated_copy(source, target):
    data = source.read_bytes()
    target.write_bytes(data[: len(data) // 2])
    return target


@pytest.mark.parametrize(
    "make, problem",
    [
        (lambda d, onnx_file: d / "missing.onnx", "file not found"),
        (
            lambda d, onnx_file: (
                (d / "corrupt.onnx").write_bytes(b"\x00not a model" * 40) and d / "corrupt.onnx"
            ),
            "not an ONNX model FleetSight can load",
        ),
        (
            lambda d, onnx_file: truncated_copy(onnx_file, d / "truncated.onnx"),
            "not an ONNX model FleetSight can load",
        ),
        (
            lambda d, onnx_file: (d / "model.tflite").write_bytes(b"x") and d / "model.tflite",
            "unknown backend",
        ),
    ],
)
def test_bad_model_files_are_refused_naming_file_and_problem(tmp_path, tiny_onnx, make, problem):
    path = make(tmp_path, tiny_onnx)
    with pytest.raises(ModelError, match=problem) as caught:
        load_backend(path)
    assert str(path) in str(caught.value)


def test_unknown_backend_name_is_refused(tiny_onnx):
    with pytest.raises(ModelError, match="unknown backend 'tensorrt'"):
        load_backend(tiny_onnx, backend="tensorrt")  # type: ignore[arg-type]


def test_onnx_without_fleetsight_metadata_is_refused_by_the_onnx_backend(tmp_path, tiny_onnx):
    model = onnx.load(str(tiny_onnx))
    del model.metadata_props[:]
    stripped = tmp_path / "stripped.onnx"
    onnx.save(model, str(stripped))
    with pytest.raises(ModelError, match="not a FleetSight ONNX export") as caught:
        OnnxBackend(stripped)
    assert "stripped.onnx" in str(caught.value)


def test_onnx_for_other_robots_is_refused(tmp_path, tiny_onnx):
    model = onnx.load(str(tiny_onnx))
    for entry in model.metadata_props:
        if entry.key == "fleetsight.metadata":
            metadata = json.loads(entry.value)
            metadata["class_names"][0] = "forklift"
            entry.value = json.dumps(metadata)
    other = tmp_path / "other.onnx"
    onnx.save(model, str(other))
    with pytest.raises(ModelError, match="robot classes"):
        OnnxBackend(other)


@pytest.mark.parametrize(
    "content, problem",
    [
        (None, "file not found"),
        ("{not json", "not a JSON document"),
        ('{"classes": ["a"]}', "invalid map"),
    ],
)
def test_bad_map_files_are_refused(tmp_path, tiny_ultralytics, content, problem):
    map_path = tmp_path / "map.json"
    if content is not None:
        map_path.write_text(content)
    with pytest.raises(ModelError, match=problem):
        UltralyticsOnnxBackend(tiny_ultralytics, map_path)


def test_map_for_a_fleetsight_model_is_refused(tmp_path, tiny_weights):
    with pytest.raises(ModelError, match="Ultralytics pose ONNX models only"):
        load_backend(tiny_weights, map_path=tmp_path / "map.json")


@pytest.mark.parametrize(
    "frame",
    [
        np.zeros((48, 64), dtype=np.uint8),  # grayscale
        np.zeros((48, 64, 1), dtype=np.uint8),  # grayscale with a channel axis
        np.zeros((0, 0, 3), dtype=np.uint8),  # empty
        np.zeros((48, 64, 3), dtype=np.float32),  # not uint8
        np.zeros((1, 64, 3), dtype=np.uint8),  # a single row: too small to letterbox
        b"raw bytes",  # not an image at all
    ],
    ids=["grayscale", "one-channel", "empty", "float", "one-row", "bytes"],
)
def test_bad_frames_are_rejected_with_a_reason(tiny_onnx, frame):
    with pytest.raises(InvalidMessage, match="expected \\(H, W, 3\\) uint8 BGR") as caught:
        detector_for(load_backend(tiny_onnx)).detect([frame])
    assert caught.value.reason == "bad_frame"


def header(encoding: str, width: int = 64, height: int = 48) -> FrameHeader:
    return FrameHeader(
        camera_id="cam0", seq=1, capture_ns=0, width=width, height=height, encoding=encoding
    )


@pytest.mark.parametrize("encoding", ["bgr8", "jpeg"])
def test_truncated_frame_payload_is_rejected(encoding):
    image = np.random.default_rng(0).integers(0, 255, (48, 64, 3), dtype=np.uint8)
    payload, _, attachment = encode_frame(image, header(encoding))
    with pytest.raises(FrameDecodeError, match="bgr8 payload has|does not decode"):
        decode_frame(payload[: len(payload) // 2], attachment)


@pytest.mark.parametrize("encoding", ["bgr8", "jpeg"])
def test_frame_of_the_wrong_size_is_rejected(encoding):
    image = np.zeros((24, 32, 3), dtype=np.uint8)
    payload, _, _ = encode_frame(image, header(encoding, 32, 24))
    # bgr8: "header says 64x48x3"; jpeg: the JPEG's own header, read before decoding.
    with pytest.raises(FrameDecodeError, match="header says|FrameHeader says 64x48"):
        decode_frame(payload, encode_message(header(encoding)))
