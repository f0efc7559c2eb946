"""What the eval and bench commands do: load models, run, print Markdown, write JSON."""

from __future__ import annotations

import json
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tqdm import tqdm

from fleetsight.arena.seeds import SeedSplitError
from fleetsight.common.errors import ConfigError
from fleetsight.robots.registry import load_registry

from ..backends.detector import Detector, DetectorParams
from ..backends.loading import RefinerOption, backend_for_file, detector_for, load_backend
from ..model_metadata import DEFAULT_WEIGHTS_PATH
from ..softnms import SoftNmsParams
from . import bench, detector_eval

EVALUATION_SCORE_THRESHOLD = 0.01
"""Detections kept for scoring: AP sweeps the score threshold itself, so it is scored on the whole
ranked list, as COCO evaluations are (the service publishes >= its score_threshold, 0.25)."""


@dataclass(frozen=True)
class EvaluatedModel:
    """The model an evaluation scores: its file (None: the shipped weights), an Ultralytics map,
    inference threads, the refiner, and the lowest detection score kept."""

    path: Path | None = None
    model_map: Path | None = None
    threads: int = 1
    refiner: RefinerOption = field(default_factory=RefinerOption)
    score_threshold: float = EVALUATION_SCORE_THRESHOLD

    @property
    def file(self) -> Path:
        return self.path or DEFAULT_WEIGHTS_PATH

    def detector(self) -> Detector:
        """The detector as the service builds it, keeping detections down to score_threshold."""
        params = DetectorParams(soft_nms=SoftNmsParams(score_threshold=self.score_threshold))
        backend = load_backend(self.file, map_path=self.model_map, threads=self.threads)
        return detector_for(backend, params, self.refiner)


@dataclass(frozen=True)
class BenchedModels:
    """What `bench detector` times: our weights (None: the shipped ones) and their ONNX export,
    the user's own model files (`model_map` applies to those), and the yolo-like reference."""

    weights: Path | None
    models: tuple[Path, ...]
    model_map: Path | None
    threads: int
    refiner: RefinerOption = field(default_factory=RefinerOption)
    reference: bool = True


def _write_json(path: Path | None, document: dict[str, Any]) -> None:
    if path is None:
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(document, indent=2) + "\n", encoding="utf-8")
    print(f"wrote {path}")


def run_labelled_evaluation(
    model: EvaluatedModel, labels: Path, images_dir: Path, json_path: Path | None
) -> int:
    """Score a lab's own COCO-keypoints set with the metrics and JSON of the arena evaluation."""
    from ..finetune.coco_labels import load_coco_keypoints

    detector = model.detector()
    registry = load_registry()
    labelled = load_coco_keypoints(labels, images_dir, registry)
    with tqdm(total=len(labelled), desc="eval detector", unit="image") as progress:
        frames = ((item.read_bgr(), item.robots) for item in labelled)
        row = detector_eval.score_frames(detector, frames, registry, progress)
    report = {
        "model": str(model.file),
        "seeds": [],
        "labels": str(labels),
        "images": len(labelled),
        "score_threshold": model.score_threshold,
        "by_height": {"all": row},
    }
    print(detector_eval.markdown_table(report))
    _write_json(json_path, report)
    return 0


def run_evaluation(
    model: EvaluatedModel,
    seeds: tuple[int, ...] | None,
    frames: int | None,
    json_path: Path | None,
    tuning: bool = False,
) -> int:
    """Score arena sequences; seeds and frames None: the plan's defaults."""
    detector = model.detector()
    given: dict[str, Any] = {"seeds": seeds, "frames_per_sequence": frames}
    try:
        plan = detector_eval.EvaluationPlan(
            tuning=tuning, **{k: v for k, v in given.items() if v is not None}
        )
    except (SeedSplitError, ValueError) as error:
        raise ConfigError(f"eval detector: {error}") from error
    with tqdm(total=plan.total_frames, desc="eval detector", unit="frame") as progress:
        report = detector_eval.DetectorEvaluation(detector, plan).run(str(model.file), progress)
    report["refiner"] = str(detector.refiner.weights_path) if detector.refiner is not None else None
    report["score_threshold"] = model.score_threshold
    print(detector_eval.markdown_table(report))
    _write_json(json_path, report)
    return 0


def run_bench(benched: BenchedModels, timing: bench.BenchTiming, json_path: Path | None) -> int:
    frames = bench.bench_frames()
    with tempfile.TemporaryDirectory(prefix="fleetsight-bench-") as folder:
        scratch = Path(folder)
        entries = _bench_entries(benched, scratch)
        onnx_refiner = _export_refiner_for_bench(benched.refiner, scratch, entries[1][1])
        runs = []
        with tqdm(total=len(entries) * len(frames), desc="bench detector", unit="run") as progress:
            for label, path, users_model in entries:
                detector = _benched_detector(benched, path, users_model, onnx_refiner)
                for frame_name, frame in frames.items():
                    runs.append(
                        bench.bench_run(label, detector, frame_name, frame, benched.threads, timing)
                    )
                    progress.update(1)
    print(bench.markdown_table(runs))
    _write_json(json_path, {"runs": [run.to_dict() for run in runs]})
    return 0


def _bench_entries(benched: BenchedModels, scratch: Path) -> list[tuple[str, Path, bool]]:
    """(label, file, whether --model-map applies: only to the user's own models) per model."""
    from ..export_onnx import export_onnx
    from .yolo_like import LABEL, export_yolo_like_onnx

    ours = benched.weights or DEFAULT_WEIGHTS_PATH
    int8 = ", INT8 refiner" if benched.refiner.precision == "int8" else ""
    entries = [
        (ours.name, ours, False),
        (f"{ours.name} (ONNX export{int8})", export_onnx(ours, scratch / "ours.onnx").path, False),
    ]
    entries += [(path.name, path, True) for path in benched.models]
    if benched.reference:
        entries.append((LABEL, export_yolo_like_onnx(scratch / "reference.onnx"), False))
    return entries


def _benched_detector(
    benched: BenchedModels, path: Path, users_model: bool, onnx_refiner: Path | None
) -> Detector:
    name = backend_for_file(path)
    map_path = benched.model_map if users_model and name == "ultralytics_onnx" else None
    # The yolo-like reference and a lab's Ultralytics export know other classes than the refiner.
    enabled = name != "ultralytics_onnx" and benched.refiner.enabled is not False
    # A model without the refiner is its pipeline's only session: its threads may spin.
    backend = load_backend(path, name, map_path, benched.threads, thread_spinning=not enabled)
    refiner = RefinerOption(
        enabled,
        onnx_refiner if name == "onnx" else benched.refiner.path,
        benched.refiner.flip_test,
    )
    return detector_for(backend, None, refiner, threads=benched.threads)


def _export_refiner_for_bench(
    refiner: RefinerOption, scratch: Path, detector_onnx: Path
) -> Path | None:
    """The refiner's ONNX twin for the ONNX rows (None when the refiner is off); precision int8:
    its INT8 twin, calibrated with `detector_onnx`'s boxes (train/quantize.py)."""
    if refiner.enabled is False:
        return None
    from ..export_onnx import export_refiner_onnx
    from ..refiner.metadata import DEFAULT_REFINER_PATH

    target = scratch / "refiner.onnx"
    export_refiner_onnx(refiner.path or DEFAULT_REFINER_PATH, target)
    if refiner.precision != "int8":
        return target
    from ..train.quantize import quantize_refiner

    return quantize_refiner(target, detector_onnx, scratch / "refiner_int8.onnx")
