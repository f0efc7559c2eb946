"""INT8 static quantisation of the keypoint refiner's ONNX export (the `fast` profile's refiner).

The refiner reads every detected robot twice (the flip test), which makes it the largest share of
the detector's CPU under ONNX Runtime (docs/detector.md, "Speed"). ONNX Runtime's QDQ format with
per-channel int8 weights and uint8 activations runs it ≈ 20 % cheaper on an AVX2 CPU; the
one-stage network gains nothing that way, so it stays float.

Calibration crops are what the refiner sees when serving: the float ONNX detector's boxes on arena
frames rendered from training seeds only (`require_training_seed`), cut by the refiner's own crop
code, each also mirrored (the flip test's reading). This module renders the arena, so it sits
beside training, never on the serving path.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np

from fleetsight.arena.scene import Arena
from fleetsight.arena.seeds import require_training_seed

from ..onnx_cache import REFINER_INT8_RECIPE

CALIBRATION_SEEDS: tuple[int, ...] = (101, 102, 103, 104, 105, 106)
"""Training seeds (< 10,000) whose frames calibrate the activations' ranges."""
CALIBRATION_HEIGHTS_M: tuple[float, ...] = (0.5, 1.0, 1.5, 2.0, 2.5)
CALIBRATION_FRAMES = 3
"""Frames per (seed, height) sequence, 15 apart: 6 x 5 x 3 = 90 frames, ~450 robots."""
QUANTIZATION_RECIPE = REFINER_INT8_RECIPE
"""Written into the quantised file's metadata; it is part of the ONNX cache key
(onnx_cache.EXPORT_RECIPE): change it with anything here that changes the quantised graph, so a
stale one is never read."""


def calibration_crops(
    detector_onnx: Path,
    refiner_onnx: Path,
    seeds: tuple[int, ...] = CALIBRATION_SEEDS,
    heights_m: tuple[float, ...] = CALIBRATION_HEIGHTS_M,
    frames: int = CALIBRATION_FRAMES,
) -> Iterator[np.ndarray]:
    """Batches (2M, 3, S, S) float32 of one frame's refiner crops, direct then mirrored, from the
    float detector's boxes on training-seed frames."""
    from ..backends.detector import Detector
    from ..backends.loading import load_backend
    from ..network.letterbox import to_network_batch
    from ..refiner.crops import crop_window, cut_crop
    from ..refiner.refine import KeypointRefiner

    refiner = KeypointRefiner.from_file(refiner_onnx, threads=1)
    detector = Detector(load_backend(detector_onnx, "onnx", threads=1), refiner=refiner)
    spec = refiner.spec
    for seed in seeds:
        for height in heights_m:
            arena = Arena.from_config(
                {"seed": require_training_seed(seed), "camera": {"height_m": height}}
            )
            for index in range(0, frames * 15, 15):
                image = arena.render(index)[0]
                boxes = [d.box_xyxy for d in detector.detect([image])[0]]
                crops = [
                    cut_crop(
                        image,
                        crop_window(np.asarray(b), spec.crop_size, spec.expand),
                        spec.crop_size,
                    )
                    for b in boxes
                ]
                if crops:
                    yield to_network_batch(crops + [crop[:, ::-1] for crop in crops])


class _Reader:
    """onnxruntime.quantization's CalibrationDataReader protocol over calibration_crops."""

    def __init__(self, batches: Iterator[np.ndarray]) -> None:
        self._batches = batches

    def get_next(self) -> dict[str, np.ndarray] | None:
        batch = next(self._batches, None)
        return None if batch is None else {"crops": batch}

    def rewind(self) -> None:  # one pass is all MinMax calibration needs
        return None


def quantize_refiner(
    refiner_onnx: Path,
    detector_onnx: Path,
    out_path: Path,
    seeds: tuple[int, ...] = CALIBRATION_SEEDS,
    heights_m: tuple[float, ...] = CALIBRATION_HEIGHTS_M,
    frames: int = CALIBRATION_FRAMES,
) -> Path:
    """Write the int8 twin of the refiner export `refiner_onnx` to `out_path` (atomically), its
    metadata kept and the recipe added; calibrated with `detector_onnx`'s boxes on the training
    seeds' frames (the defaults are what the export ships; fewer only for tests)."""
    import onnx
    from onnxruntime.quantization import QuantFormat, QuantType, quantize_static

    from ..export_onnx import set_metadata

    temporary = out_path.with_suffix(out_path.suffix + ".partial")
    out_path.parent.mkdir(parents=True, exist_ok=True)
    quantize_static(
        str(refiner_onnx),
        str(temporary),
        _Reader(calibration_crops(detector_onnx, refiner_onnx, seeds, heights_m, frames)),
        quant_format=QuantFormat.QDQ,
        activation_type=QuantType.QUInt8,
        weight_type=QuantType.QInt8,
        per_channel=True,
    )
    source = onnx.load(str(refiner_onnx))
    model = onnx.load(str(temporary))
    properties = {p.key: p.value for p in source.metadata_props}
    properties["fleetsight.quantization"] = QUANTIZATION_RECIPE
    set_metadata(model, properties)
    onnx.save(model, str(temporary))
    temporary.replace(out_path)
    return out_path
