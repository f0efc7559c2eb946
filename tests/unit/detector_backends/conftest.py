"""Tiny model files built once per test session: a KeypointNet weights file, its ONNX export, and an
Ultralytics-layout pose ONNX (random weights)."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from fleetsight.detector.evaluation.yolo_like import YoloLikeShape, export_yolo_like_onnx
from fleetsight.detector.export_onnx import export_onnx, export_refiner_onnx
from fleetsight.detector.model_file import save_model_file
from fleetsight.detector.model_metadata import metadata_for_registry
from fleetsight.detector.network.model import KeypointNet
from fleetsight.detector.network.spec import NetworkSpec
from fleetsight.robots.registry import load_registry

TINY_INPUT = (64, 96)  # height, width: multiples of the largest stride (32)


@pytest.fixture(scope="session")
def tiny_weights(tmp_path_factory) -> Path:
    registry = load_registry()
    torch.manual_seed(3)
    spec = NetworkSpec(
        num_classes=len(registry.class_names), num_keypoints=22, embedding_dim=8, width=0.25
    )
    network = KeypointNet(spec).eval()
    path = tmp_path_factory.mktemp("weights") / "tiny.pt"
    return save_model_file(path, network, metadata_for_registry(registry, *TINY_INPUT, spec))


@pytest.fixture(scope="session")
def tiny_onnx(tiny_weights) -> Path:
    """The tiny net's ONNX export with the shipped refiner's export beside it, as `export detector
    --onnx` leaves them (the onnx backend looks for the refiner there)."""
    from fleetsight.detector.refiner.metadata import DEFAULT_REFINER_PATH
    from fleetsight.detector.refiner.onnx_refiner import ONNX_REFINER_NAME

    path = export_onnx(tiny_weights, tiny_weights.with_suffix(".onnx")).path
    export_refiner_onnx(DEFAULT_REFINER_PATH, path.parent / ONNX_REFINER_NAME)
    return path


@pytest.fixture(scope="session")
def tiny_ultralytics(tmp_path_factory) -> Path:
    """1 class, 17 keypoints, with Ultralytics-style metadata_props (names, kpt_shape, imgsz)."""
    shape = YoloLikeShape(64, 64, width=0.25, repeats=(1, 1, 1, 1))
    return export_yolo_like_onnx(tmp_path_factory.mktemp("ultra") / "pose.onnx", shape)


@pytest.fixture(scope="session")
def tiny_ultralytics_bare(tmp_path_factory) -> Path:
    """Same layout, 2 classes and 22 keypoints, no metadata: only a map file or the shape says."""
    shape = YoloLikeShape(64, 64, 0.25, (1, 1, 1, 1), num_classes=2, num_keypoints=22)
    path = tmp_path_factory.mktemp("bare") / "bare.onnx"
    return export_yolo_like_onnx(path, shape, ultralytics_metadata=False)
