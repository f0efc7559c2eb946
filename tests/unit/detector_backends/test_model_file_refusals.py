"""A corrupt model file or a missing ONNX export: one line that names the file, says what was
expected there and how to make it, never torch's advice to load with weights_only=False."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from fleetsight.common.errors import ModelError
from fleetsight.detector.service import make_detector
from fleetsight.detector.settings import NetworkDetectorSettings

GARBAGE = bytes(range(200, 256)) * 3  # not a zip, not a pickle, not a protobuf


@pytest.fixture
def garbage(tmp_path) -> dict[str, Path]:
    files = {suffix: tmp_path / f"garbage{suffix}" for suffix in (".pt", ".onnx")}
    for path in files.values():
        path.write_bytes(GARBAGE)
    return files


def refusal(settings: NetworkDetectorSettings) -> str:
    """The detector service's own start-up path (make_detector), refused."""
    with pytest.raises(ModelError) as caught:
        make_detector(settings)
    message = str(caught.value)
    assert "\n" not in message
    assert "weights_only" not in message
    return message


def test_a_corrupt_weights_file_is_not_a_fleetsight_weights_file(garbage):
    message = refusal(NetworkDetectorSettings(weights=str(garbage[".pt"])))
    assert message.startswith(f"detector weights {garbage['.pt']}: not a FleetSight detector")
    assert "corrupt" in message
    assert "'fleetsight.detector.keypointnet'" in message
    assert "`fleetsight train detector`" in message


def test_a_corrupt_refiner_weights_file_says_the_same(garbage):
    message = refusal(NetworkDetectorSettings(refiner_weights=str(garbage[".pt"])))
    assert message.startswith(f"refiner weights {garbage['.pt']}: not a FleetSight refiner")
    assert "'fleetsight.detector.refiner'" in message
    assert "`fleetsight train refiner`" in message


def test_a_pickle_of_foreign_objects_is_refused_without_advice_to_trust_it(tmp_path):
    import torch

    path = tmp_path / "foreign.pt"
    torch.save({"format": "fleetsight.detector.keypointnet", "extra": Path("x")}, path)
    message = refusal(NetworkDetectorSettings(weights=str(path)))
    assert "not a FleetSight detector weights file" in message
    assert "trust" not in message and "safe_globals" not in message


def test_a_corrupt_onnx_file_is_named_with_what_was_expected(garbage):
    message = refusal(NetworkDetectorSettings(backend="onnx", weights=str(garbage[".onnx"])))
    assert message.startswith(f"detector model {garbage['.onnx']}: not an ONNX model")
    assert "`fleetsight export detector --onnx`" in message
    assert "ONNX Runtime: Protobuf parsing failed" in message
    assert "[ONNXRuntimeError]" not in message


def test_a_corrupt_refiner_onnx_file_is_named_as_the_refiner(garbage):
    message = refusal(NetworkDetectorSettings(refiner_weights=str(garbage[".onnx"])))
    assert message.startswith(f"refiner model {garbage['.onnx']}: not an ONNX model")
    assert "keypoint_refiner.onnx" in message


def test_backend_onnx_without_an_export_names_the_export_command(tmp_path, monkeypatch):
    # The shipped weights' folder or the cache may hold an export (a user or `up` ran it): point
    # the cache at an empty folder and find no export beside the weights either.
    from fleetsight.detector import onnx_cache

    monkeypatch.setenv(onnx_cache.CACHE_ENV, str(tmp_path))
    monkeypatch.setattr(onnx_cache, "shipped_onnx_path", lambda int8=False: None)
    wanted = onnx_cache.cached_export_dir() / "keypointnet_small.onnx"
    assert wanted.parent.parent == tmp_path
    message = refusal(NetworkDetectorSettings(backend="onnx"))
    assert message.startswith(f"detector model {wanted}: file not found")
    assert "which `fleetsight up` and `run` write" in message
    assert f"run `fleetsight export detector --onnx --out {wanted}`" in message
    assert "keypoint_refiner.onnx beside it" in message


def test_backend_onnx_with_a_missing_file_names_the_command_that_writes_it(tmp_path):
    wanted = tmp_path / "lab.onnx"
    message = refusal(NetworkDetectorSettings(backend="onnx", weights=str(wanted)))
    assert f"run `fleetsight export detector --onnx --out {wanted}`" in message


@pytest.mark.parametrize(
    "flag, suffix, start",
    [
        ("--model", ".pt", "detector weights"),
        ("--model", ".onnx", "detector model"),
        ("--refiner", ".pt", "refiner weights"),
        ("--refiner", ".onnx", "refiner model"),
    ],
)
def test_eval_detector_refuses_a_corrupt_file_in_one_line(garbage, flag, suffix, start):
    result = subprocess.run(
        [sys.executable, "-m", "fleetsight.cli", "eval", "detector", flag, str(garbage[suffix])],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2, result.stderr
    assert result.stderr.startswith(f"fleetsight: error: {start} {garbage[suffix]}: not a")
    assert result.stderr.strip().count("\n") == 0, result.stderr
    assert "Traceback" not in result.stderr and "weights_only" not in result.stderr
