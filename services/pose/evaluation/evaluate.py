"""`fleetsight eval pose`: PnP-FT on arena sequences at three camera heights, per keypoint source.

Variants (keypoint source x estimator settings):
  true_keypoints_1px          true keypoints + N(0, 1 px), default PnPFTSettings (the solver's
                              limit; the ground-plane prior is on by default)
  true_keypoints_1px_free     the same with the ground-plane prior off
  true_keypoints_1px_depth    the defaults plus aligned depth (renders every frame: slower)
  detector                    the shipped detector's keypoints from the rendered pixels (the real
                              pipeline: keypoint network + refiner), default PnPFTSettings
  detector_free               the same with the ground-plane prior off
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from tqdm import tqdm

from fleetsight.arena.seeds import require_evaluation_seed, require_training_seed
from fleetsight.pose.pnp_ft import PnPFT
from fleetsight.pose.settings import PnPFTSettings

from .report import (
    failure_reasons,
    markdown_tables,
    plot_error_distribution,
    plot_errors_over_time,
    summarize,
    summarize_by_seed,
)
from .scenarios import HEIGHTS_M, PoseRecord, run_sequence, scenarios
from .sources import DetectorKeypointSource, KeypointSource, TrueKeypointSource

DEFAULT_SEEDS = (10_000, 10_001, 10_002, 10_003, 10_004)
VARIANTS = (
    "true_keypoints_1px",
    "true_keypoints_1px_free",
    "true_keypoints_1px_depth",
    "detector",
    "detector_free",
)
DEFAULT_VARIANTS = ("true_keypoints_1px", "true_keypoints_1px_free", "detector", "detector_free")


def _variant_settings(variant: str) -> tuple[PnPFTSettings, bool]:
    """(estimator settings, whether the variant needs rendered depth)."""
    if variant not in VARIANTS:
        raise ValueError(
            f"unknown pose evaluation variant {variant!r}; known: {', '.join(VARIANTS)}"
        )
    free = variant.endswith("_free")
    return PnPFTSettings.model_validate({"ground_plane": {"enabled": not free}}), variant.endswith(
        "_depth"
    )


def evaluate_pose(
    seeds: Iterable[int] = DEFAULT_SEEDS,
    variants: Iterable[str] = DEFAULT_VARIANTS,
    frames: int = 150,
    stride: int = 3,
    heights: tuple[float, ...] = HEIGHTS_M,
    detector_source: KeypointSource | None = None,
    tuning: bool = False,
) -> tuple[dict[str, Any], dict[str, list[PoseRecord]]]:
    """(the issue's JSON document, the per-pose records by variant); detector variants need
    detector_source. tuning: the seeds are training-range ones (< 10,000), for choosing settings
    and diagnosing; otherwise evaluation seeds only."""
    check = require_training_seed if tuning else require_evaluation_seed
    seeds = [check(seed) for seed in seeds]
    plan = [(variant, *_variant_settings(variant)) for variant in variants]
    if any(v.startswith("detector") for v, _, _ in plan) and detector_source is None:
        raise ValueError("detector variants need a detector source")
    records: dict[str, list[PoseRecord]] = {variant: [] for variant, _, _ in plan}
    jobs = [
        (variant, settings, depth, scenario, seed)
        for variant, settings, depth in plan
        for scenario in scenarios(heights)
        for seed in seeds
    ]
    for variant, settings, depth, scenario, seed in tqdm(jobs, desc="eval pose", unit="sequence"):
        source = _keypoint_source(variant, seed, detector_source)
        estimator = PnPFT(settings, seed=seed)
        records[variant].extend(
            run_sequence(scenario, seed, source, estimator, frames, stride, use_depth=depth)
        )
    document = {
        "seeds": seeds,
        "frames": frames,
        "stride": stride,
        "by_height": summarize(records),
        "by_seed": summarize_by_seed(records),
        "failures": {variant: failure_reasons(rows) for variant, rows in records.items()},
    }
    return document, records


def _keypoint_source(
    variant: str, seed: int, detector_source: KeypointSource | None
) -> KeypointSource:
    """The detector's keypoints for the detector variants, else true keypoints + N(0, 1 px)."""
    if not variant.startswith("detector"):
        return TrueKeypointSource(1.0, seed=seed)
    if detector_source is None:
        raise ValueError("detector variants need a detector source")
    return detector_source


def shipped_detector_source(
    model: Path | None = None, profile: str | None = None
) -> DetectorKeypointSource:
    """The detector as the detector service runs it by default (torch, one thread, refiner on),
    or under a config ``profile`` (accurate, fast: the shipped weights' ONNX export, written
    into the export cache first if it is not there, as `fleetsight up` does)."""
    from fleetsight.detector.backends.loading import detector_for, detector_from_settings
    from fleetsight.detector.backends.torch_backend import TorchBackend

    if profile is None:
        detector = detector_for(TorchBackend(model, threads=1))
    else:
        from fleetsight.detector.settings import PROFILE_MODELS, NetworkDetectorSettings

        settings = NetworkDetectorSettings.model_validate(PROFILE_MODELS[profile])
        if settings.backend == "onnx":
            from fleetsight.detector.export_onnx import export_shipped_to_cache

            export_shipped_to_cache(settings.refiner_precision == "int8")
        detector = detector_from_settings(settings)
    return DetectorKeypointSource(lambda image: detector.detect([image])[0])


def run_eval_command(
    seeds: list[int],
    variants: list[str],
    frames: int,
    stride: int,
    json_path: Path | None,
    plot_path: Path | None,
    model: Path | None = None,
    tuning: bool = False,
    profile: str | None = None,
) -> int:
    needs_detector = any(v.startswith("detector") for v in variants)
    source = shipped_detector_source(model, profile) if needs_detector else None
    document, records = evaluate_pose(
        seeds, variants, frames, stride, detector_source=source, tuning=tuning
    )
    for variant in records:
        print(markdown_tables(document["by_height"], variant, document["by_seed"]), end="\n\n")
    if json_path is not None:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(json.dumps(document, indent=2) + "\n")
        print(f"wrote {json_path}")
    if plot_path is not None:
        print(f"wrote {plot_error_distribution(records, plot_path)}")
        over_time = plot_path.with_name(f"{plot_path.stem}_over_time{plot_path.suffix}")
        print(f"wrote {plot_errors_over_time(records, over_time)}")
    return 0
