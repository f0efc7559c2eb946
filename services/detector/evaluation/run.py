"""What the eval and bench commands do: load models, run, print Markdown, write JSON."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

from fleetsight.common.errors import ConfigError

from ..backends.detector import Detector, DetectorParams
from ..model_file import DEFAULT_WEIGHTS_PATH
from ..softnms import SoftNmsParams
from .model_loading import RefinerOption, backend_for_file, detector_for, load_backend

EVALUATION_SCORE_THRESHOLD = 0.01
"""Detections kept for scoring: AP sweeps the score threshold itself, so it is scored on the whole
ranked list, as COCO evaluations are (the service publishes >= its score_threshold, 0.25)."""


def _write_json(path: Path | None, document: dict[str, object]) -> None:
    if path is None:
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(document, indent=2) + "\n", encoding="utf-8")
    print(f"wrote {path}")


def _evaluated_detector(
    model_path: Path,
    model_map: Path | None,
    threads: int,
    refiner: RefinerOption,
    score_threshold: float,
) -> Detector:
    """The detector as the service builds it, keeping detections down to `score_threshold`."""
    params = DetectorParams(soft_nms=SoftNmsParams(score_threshold=score_threshold))
    return detector_for(
        load_backend(model_path, map_path=model_map, threads=threads),
        params,
        refiner=refiner.enabled,
        refiner_path=refiner.path,
        refiner_flip_test=refiner.flip_test,
    )


def run_labelled_evaluation(
    model: Path | None,
    model_map: Path | None,
    labels: Path,
    images_dir: Path,
    threads: int,
    json_path: Path | None,
    refiner: RefinerOption = RefinerOption(),
    score_threshold: float = EVALUATION_SCORE_THRESHOLD,
) -> int:
    """Score a lab's own COCO-keypoints set with the metrics and JSON of the arena evaluation."""
    from tqdm import tqdm

    from fleetsight.robots.registry import load_registry

    from ..finetune.coco_labels import load_coco_keypoints
    from .detector_eval import markdown_table, score_frames

    model_path = model or DEFAULT_WEIGHTS_PATH
    detector = _evaluated_detector(model_path, model_map, threads, refiner, score_threshold)
    registry = load_registry()
    labelled = load_coco_keypoints(labels, images_dir, registry)
    with tqdm(total=len(labelled), desc="eval detector", unit="image") as progress:
        row = score_frames(
            detector, ((item.read_bgr(), item.robots) for item in labelled), registry, progress
        )
    report = {
        "model": str(model_path),
        "seeds": [],
        "labels": str(labels),
        "images": len(labelled),
        "score_threshold": score_threshold,
        "by_height": {"all": row},
    }
    print(markdown_table(report))
    _write_json(json_path, report)
    return 0


def run_evaluation(
    model: Path | None,
    model_map: Path | None,
    seeds: tuple[int, ...] | None,
    frames: int | None,
    threads: int,
    json_path: Path | None,
    refiner: RefinerOption = RefinerOption(),
    tuning: bool = False,
    score_threshold: float = EVALUATION_SCORE_THRESHOLD,
) -> int:
    from tqdm import tqdm

    from fleetsight.arena.seeds import SeedSplitError

    from .detector_eval import DetectorEvaluation, EvaluationPlan, markdown_table

    model_path = model or DEFAULT_WEIGHTS_PATH
    detector = _evaluated_detector(model_path, model_map, threads, refiner, score_threshold)
    try:
        plan = EvaluationPlan(
            tuning=tuning,
            **{
                k: v
                for k, v in (("seeds", seeds), ("frames_per_sequence", frames))
                if v is not None
            },
        )
    except (SeedSplitError, ValueError) as error:
        raise ConfigError(f"eval detector: {error}") from error
    with tqdm(total=plan.total_frames, desc="eval detector", unit="frame") as progress:
        report = DetectorEvaluation(detector, plan).run(str(model_path), progress)
    report["refiner"] = str(detector.refiner.weights_path) if detector.refiner is not None else None
    report["score_threshold"] = score_threshold
    print(markdown_table(report))
    _write_json(json_path, report)
    return 0


def run_bench(
    weights: Path | None,
    models: list[Path],
    model_map: Path | None,
    threads: int,
    iterations: int,
    warmup: int,
    budget_s: float,
    reference: bool,
    json_path: Path | None,
    refiner: RefinerOption = RefinerOption(),
) -> int:
    from tqdm import tqdm

    from ..export_onnx import export_onnx
    from .bench import bench_frames, bench_run, markdown_table
    from .yolo_like import LABEL, export_yolo_like_onnx

    ours = weights or DEFAULT_WEIGHTS_PATH
    frames = bench_frames()
    with tempfile.TemporaryDirectory(prefix="fleetsight-bench-") as scratch:
        # (label, file, whether --model-map applies: only to the user's own models)
        entries: list[tuple[str, Path, bool]] = [(ours.name, ours, False)]
        entries.append(
            (
                f"{ours.name} (ONNX export)",
                export_onnx(ours, Path(scratch) / "ours.onnx").path,
                False,
            )
        )
        onnx_refiner = _export_refiner_for_bench(refiner, Path(scratch))
        entries += [(path.name, path, True) for path in models]
        if reference:
            entries.append((LABEL, export_yolo_like_onnx(Path(scratch) / "reference.onnx"), False))
        runs = []
        with tqdm(total=len(entries) * len(frames), desc="bench detector", unit="run") as progress:
            for label, path, users_model in entries:
                name = backend_for_file(path)
                map_path = model_map if users_model and name == "ultralytics_onnx" else None
                # The yolo-like reference and a lab's Ultralytics export know other classes than the refiner.
                enabled = name != "ultralytics_onnx" and refiner.enabled is not False
                # A model without the refiner is its pipeline's only session: its threads may spin.
                backend = load_backend(path, name, map_path, threads, thread_spinning=not enabled)
                refiner_path = onnx_refiner if name == "onnx" else refiner.path
                detector = detector_for(
                    backend,
                    refiner=enabled,
                    refiner_path=refiner_path,
                    threads=threads,
                    refiner_flip_test=refiner.flip_test,
                )
                for frame_name, frame in frames.items():
                    runs.append(
                        bench_run(
                            label,
                            detector,
                            frame_name,
                            frame,
                            threads,
                            iterations,
                            warmup,
                            budget_s,
                        )
                    )
                    progress.update(1)
    print(markdown_table(runs))
    _write_json(json_path, {"runs": [run.to_dict() for run in runs]})
    return 0


def _export_refiner_for_bench(refiner: RefinerOption, scratch: Path) -> Path | None:
    """The refiner's ONNX twin for the ONNX rows (None when the refiner is off)."""
    if refiner.enabled is False:
        return None
    from ..refiner.model_file import DEFAULT_REFINER_PATH
    from ..refiner.onnx_refiner import export_refiner_onnx

    target = scratch / "refiner.onnx"
    export_refiner_onnx(refiner.path or DEFAULT_REFINER_PATH, target)
    return target
