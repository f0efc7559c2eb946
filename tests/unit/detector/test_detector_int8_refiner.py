"""The refiner's INT8 twin (train/quantize.py, `refiner_precision: int8`, the `fast` profile): it
reads the same robots as the float export within stated tolerances, carries its metadata, is
refused with a reason where it cannot run, and changes the ONNX cache key when its recipe does."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import numpy as np
import onnx
import pytest

from fleetsight.arena.scene import Arena
from fleetsight.common.errors import ModelError
from fleetsight.detector import onnx_cache
from fleetsight.detector.backends.detector import Detector
from fleetsight.detector.backends.loading import RefinerOption, detector_for, load_backend
from fleetsight.detector.network.letterbox import to_network_batch
from fleetsight.detector.settings import NetworkDetectorSettings

# Float against INT8 on the shipped weights (docs/detector.md, "Speed": 0.16-0.30 px mean, 1.3 px
# at most on training seeds 3 and 7 with the shipped calibration); the test's calibration is a
# tenth of it, so the bounds leave room.
MEAN_KEYPOINT_PX = 0.6
MAX_KEYPOINT_PX = 3.0
SCORE = 0.05


@pytest.fixture(scope="module")
def exports(tmp_path_factory) -> Path:
    """The shipped detector and refiner exported, and the refiner quantised on a small
    calibration set (training seeds only)."""
    from fleetsight.detector.export_onnx import export_onnx, export_refiner_onnx
    from fleetsight.detector.refiner.metadata import DEFAULT_REFINER_PATH
    from fleetsight.detector.train.quantize import quantize_refiner

    folder = tmp_path_factory.mktemp("int8")
    detector = export_onnx(out_path=folder / onnx_cache.DETECTOR_ONNX_NAME).path
    refiner = folder / onnx_cache.REFINER_ONNX_NAME
    export_refiner_onnx(DEFAULT_REFINER_PATH, refiner)
    quantize_refiner(
        refiner, detector, folder / onnx_cache.REFINER_INT8_ONNX_NAME, (201,), (1.0, 2.0), 1
    )
    return detector


def _detector(model: Path, precision: Literal["float32", "int8"]) -> Detector:
    backend = load_backend(model, "onnx", threads=1)
    return detector_for(backend, refiner=RefinerOption(precision=precision), threads=1)


@pytest.mark.timeout(300)
def test_int8_reads_the_same_robots_as_the_float_refiner(exports):
    float_detector, int8_detector = _detector(exports, "float32"), _detector(exports, "int8")
    assert int8_detector.refiner is not None
    assert int8_detector.refiner.weights_path.name == onnx_cache.REFINER_INT8_ONNX_NAME
    compared = 0
    for seed in (3, 7):  # training seeds: nothing is chosen on them
        arena = Arena.from_config(
            {"seed": seed, "motion": {"robots": 4}, "camera": {"height_m": 1.5}}
        )
        image = arena.render(0)[0]
        found_float = float_detector.detect([image])[0]
        found_int8 = int8_detector.detect([image])[0]
        assert len(found_float) == len(found_int8) >= 3
        for a, b in zip(found_float, found_int8, strict=True):
            assert a.class_id == b.class_id
            assert np.allclose(a.box_xyxy, b.box_xyxy, atol=1e-3)  # the network is float
            assert abs(a.score - b.score) <= SCORE
            keypoints_a, keypoints_b = np.array(a.keypoints), np.array(b.keypoints)
            seen = keypoints_a[:, 2] > 0.5
            distance = np.linalg.norm(keypoints_a[seen, :2] - keypoints_b[seen, :2], axis=1)
            assert distance.mean() <= MEAN_KEYPOINT_PX
            assert distance.max() <= MAX_KEYPOINT_PX
            compared += 1
    assert compared >= 6


def test_the_int8_file_is_quantised_and_keeps_the_refiners_metadata(exports):
    from fleetsight.detector.refiner.onnx_refiner import OnnxRefinerRuntime
    from fleetsight.robots.registry import load_registry

    path = exports.parent / onnx_cache.REFINER_INT8_ONNX_NAME
    model = onnx.load(str(path))
    properties = {p.key: p.value for p in model.metadata_props}
    assert properties["fleetsight.quantization"] == onnx_cache.REFINER_INT8_RECIPE
    operators = {node.op_type for node in model.graph.node}
    assert {"QuantizeLinear", "DequantizeLinear"} <= operators
    runtime = OnnxRefinerRuntime(path, load_registry())
    assert runtime.metadata.network.crop_size == 96
    assert path.stat().st_size < (exports.parent / onnx_cache.REFINER_ONNX_NAME).stat().st_size / 2


def test_a_missing_int8_twin_is_refused_naming_the_export_command(exports, tmp_path):
    lone = tmp_path / onnx_cache.DETECTOR_ONNX_NAME
    lone.write_bytes(exports.read_bytes())
    with pytest.raises(ModelError, match="fleetsight export detector --onnx --int8"):
        _detector(lone, "int8")


def test_int8_behind_torch_is_refused():
    from fleetsight.detector.backends.torch_backend import TorchBackend

    with pytest.raises(ModelError, match="ONNX Runtime only"):
        detector_for(TorchBackend(threads=1), refiner=RefinerOption(precision="int8"))


@pytest.mark.parametrize(
    ("settings", "reason"),
    [
        ({"backend": "torch"}, "ONNX Runtime only"),
        ({"backend": "onnx", "refiner": False}, "refiner is false"),
        ({"backend": "onnx", "refiner_weights": "/models/r.onnx"}, "not both"),
    ],
)
def test_int8_settings_that_cannot_run_are_refused_with_the_reason(settings, reason):
    with pytest.raises(ValueError, match=reason):
        NetworkDetectorSettings(refiner_precision="int8", **settings)


def test_the_cache_key_changes_with_the_export_recipe(tmp_path, monkeypatch):
    first, second = tmp_path / "a.pt", tmp_path / "b.pt"
    first.write_bytes(b"one")
    second.write_bytes(b"two")
    before = onnx_cache.shipped_fingerprint(first, second)
    assert onnx_cache.REFINER_INT8_RECIPE in onnx_cache.EXPORT_RECIPE
    monkeypatch.setattr(onnx_cache, "EXPORT_RECIPE", onnx_cache.EXPORT_RECIPE + "-next")
    assert onnx_cache.shipped_fingerprint(first, second) != before


def test_a_folder_without_the_int8_twin_is_no_export_for_int8(tmp_path, monkeypatch):
    monkeypatch.setenv(onnx_cache.CACHE_ENV, str(tmp_path))
    if onnx_cache.shipped_onnx_path() is not None:
        pytest.skip("the weights folder holds an export of its own; the cache is not read")
    folder = onnx_cache.cached_export_dir()
    folder.mkdir(parents=True)
    for name in onnx_cache.EXPORT_FILES:
        (folder / name).write_bytes(b"onnx")
    assert onnx_cache.shipped_onnx_path() == folder / onnx_cache.DETECTOR_ONNX_NAME
    assert onnx_cache.shipped_onnx_path(int8=True) is None
    (folder / onnx_cache.REFINER_INT8_ONNX_NAME).write_bytes(b"onnx")
    assert onnx_cache.shipped_onnx_path(int8=True) == folder / onnx_cache.DETECTOR_ONNX_NAME


def test_mirroring_the_float_batch_equals_batching_mirrored_crops():
    crops = list(np.random.default_rng(0).integers(0, 256, (3, 96, 96, 3), dtype=np.uint8))
    mirrored = to_network_batch([crop[:, ::-1] for crop in crops])
    assert np.array_equal(to_network_batch(crops)[..., ::-1], mirrored)


@pytest.mark.parametrize(
    ("arguments", "reason"),
    [
        (
            ["--profile", "fast", "--model", "x.onnx"],
            "--profile fast chooses the model and refiner itself; drop --model",
        ),
        (
            ["--profile", "accurate", "--no-refiner", "--refiner-precision", "int8"],
            "drop --no-refiner, --refiner-precision",
        ),
        (
            ["--refiner-precision", "int8", "--no-refiner"],
            "--refiner-precision int8 needs the refiner",
        ),
        (["--refiner-precision", "int8", "--refiner", "r.onnx"], "not both"),
        (["--refiner-precision", "int8", "--tuning-seeds", "1"], "ONNX Runtime only"),
    ],
)
def test_eval_detector_refuses_flags_that_contradict_with_the_reason(arguments, reason, capsys):
    from fleetsight.cli import main

    assert main(["eval", "detector", *arguments]) != 0
    assert reason in capsys.readouterr().err


def test_eval_detector_profile_scores_what_the_profile_serves(monkeypatch, exports):
    import argparse

    import fleetsight.detector.export_onnx as export
    from fleetsight.detector.eval_commands import _profile_model

    def given(profile: str) -> argparse.Namespace:
        return argparse.Namespace(
            profile=profile,
            model=None,
            model_map=None,
            refiner=None,
            no_refiner=False,
            refiner_precision="float32",
            refiner_flip_test=None,
        )

    monkeypatch.setattr(export, "export_shipped_to_cache", lambda int8=False: exports)
    path, refiner = _profile_model(given("fast"))
    assert (path, refiner.precision, refiner.flip_test) == (exports, "float32", True)
    path, refiner = _profile_model(given("accurate"))
    assert path is None and refiner.path is None  # the shipped .pt files, under torch
