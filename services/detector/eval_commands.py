"""`fleetsight export detector --onnx`, `fleetsight eval detector`, `fleetsight bench detector`."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from fleetsight.cli import CommandRegistry

    from .backends.loading import RefinerOption


def _seed_list(text: str) -> tuple[int, ...]:
    try:
        seeds = tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--seeds must be comma-separated integers, got {text!r}"
        ) from None
    if not seeds:
        raise argparse.ArgumentTypeError("--seeds needs at least one seed")
    return seeds


def register(registry: CommandRegistry) -> None:
    _register_export(registry)
    _register_eval(registry)
    _register_bench(registry)


def _register_export(registry: CommandRegistry) -> None:
    export = registry.noun(
        "export", "detector", help="export detector weights to ONNX (metadata inside)"
    )
    export.add_argument(
        "--onnx", action="store_true", required=True, help="export to ONNX (the only format)"
    )
    export.add_argument("--model", type=Path, help="weights file (default: the shipped weights)")
    export.add_argument(
        "--out", type=Path, help="ONNX file to write (default: the weights path with .onnx)"
    )
    export.add_argument(
        "--refiner",
        type=Path,
        metavar="FILE",
        help="keypoint refiner weights to export too (default: the shipped file)",
    )
    export.add_argument(
        "--refiner-out",
        type=Path,
        help="its ONNX file (default: keypoint_refiner.onnx beside the detector's ONNX file)",
    )
    export.add_argument("--no-refiner", action="store_true", help="export the detector only")
    export.add_argument(
        "--int8",
        action="store_true",
        help="also write the refiner's INT8 twin (keypoint_refiner_int8.onnx beside its export, "
        "calibrated on training-seed renders; what `refiner_precision: int8` reads)",
    )
    export.set_defaults(handler=_export)


def _register_eval(registry: CommandRegistry) -> None:
    evaluate = registry.noun(
        "eval", "detector", help="keypoint/box AP and keypoint error on arena sequences"
    )
    evaluate.add_argument(
        "--seeds", type=_seed_list, help="evaluation seeds, >= 10000 (default 10000-10004)"
    )
    evaluate.add_argument(
        "--tuning-seeds",
        type=_seed_list,
        help="training-range seeds (< 10000) instead, for choosing settings (not evaluation "
        "figures)",
    )
    evaluate.add_argument(
        "--model", type=Path, help="any supported model file (default: the shipped weights)"
    )
    evaluate.add_argument(
        "--model-map", type=Path, help="JSON map for an Ultralytics pose ONNX model"
    )
    evaluate.add_argument(
        "--frames", type=int, help="frames per sequence (default 12, 0.5 s apart)"
    )
    evaluate.add_argument(
        "--threads",
        type=int,
        default=1,
        help="inference threads (default 1: accuracy does not need speed, and one thread leaves a "
        "core for rendering)",
    )
    evaluate.add_argument(
        "--coco",
        type=Path,
        metavar="LABELS.json",
        help="score a labelled COCO-keypoints set instead of arena sequences (needs --images)",
    )
    evaluate.add_argument(
        "--images", type=Path, metavar="DIR", help="folder of the --coco label file's images"
    )
    evaluate.add_argument(
        "--score-threshold",
        type=float,
        default=0.01,  # evaluation/run.py: EVALUATION_SCORE_THRESHOLD
        help="keep detections scoring at least this (default 0.01: AP sweeps the score threshold "
        "itself, so it is scored on the whole ranked list, as COCO evaluations are; the service "
        "publishes >= detector.model.score_threshold, 0.25)",
    )
    evaluate.add_argument("--json", type=Path, help="write the figures as JSON here")
    evaluate.add_argument(
        "--profile",
        choices=("accurate", "fast"),
        help="score the detector a config profile serves (fast: the shipped weights' ONNX export, "
        "exported into the cache first if missing); not with --model or the refiner flags other "
        "than --no-refiner-flip-test",
    )
    _add_refiner_arguments(evaluate)
    evaluate.set_defaults(handler=_evaluate)


def _register_bench(registry: CommandRegistry) -> None:
    bench = registry.noun(
        "bench", "detector", help="ms per frame at 640x480 and 1920x1080, torch and ONNX Runtime"
    )
    bench.add_argument(
        "--model",
        type=Path,
        action="append",
        help="a model file to time beside ours (repeatable; .pt, our .onnx, Ultralytics pose "
        ".onnx)",
    )
    bench.add_argument(
        "--model-map", type=Path, help="JSON map for the Ultralytics pose ONNX model(s)"
    )
    bench.add_argument(
        "--weights", type=Path, help="our weights file (default: the shipped weights)"
    )
    bench.add_argument("--threads", type=int, default=2, help="inference threads (default 2)")
    bench.add_argument(
        "--iterations", type=int, default=50, help="timed calls per run (default 50)"
    )
    bench.add_argument("--warmup", type=int, default=5, help="untimed calls first (default 5)")
    bench.add_argument(
        "--seconds",
        type=float,
        default=15.0,
        help="per run, stop timing after this many seconds (at least 10 calls; default 15)",
    )
    bench.add_argument(
        "--no-reference",
        action="store_true",
        help="skip the yolo-n-pose-like architecture (random weights) reference",
    )
    bench.add_argument("--json", type=Path, help="write the runs as JSON here")
    _add_refiner_arguments(bench)
    bench.set_defaults(handler=_bench)


def _add_refiner_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--refiner",
        type=Path,
        metavar="FILE",
        help="keypoint refiner weights (default: the shipped file, behind our own models only)",
    )
    parser.add_argument(
        "--no-refiner", action="store_true", help="keypoints from the one-stage head alone"
    )
    parser.add_argument(
        "--refiner-flip-test",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="the refiner also reads each crop mirrored and averages (smaller error, twice its "
        "time; default: on where the refiner runs)",
    )
    parser.add_argument(
        "--refiner-precision",
        choices=("float32", "int8"),
        default="float32",
        help="int8: the refiner's INT8 twin under ONNX Runtime (keypoint_refiner_int8.onnx "
        "beside an ONNX --model; what the fast profile serves)",
    )


def _refiner_option(arguments: argparse.Namespace) -> RefinerOption:
    from fleetsight.common.errors import ConfigError

    from .backends.loading import RefinerOption

    if arguments.no_refiner and arguments.refiner is not None:
        raise ConfigError("--refiner FILE and --no-refiner contradict each other")
    if arguments.no_refiner and arguments.refiner_flip_test:
        raise ConfigError("--refiner-flip-test needs the refiner; drop --no-refiner")
    if arguments.refiner_precision == "int8" and arguments.no_refiner:
        raise ConfigError("--refiner-precision int8 needs the refiner; drop --no-refiner")
    if arguments.refiner_precision == "int8" and arguments.refiner is not None:
        raise ConfigError(
            "--refiner-precision int8 reads keypoint_refiner_int8.onnx beside the ONNX model; "
            "give --refiner FILE (an INT8 .onnx runs as it is) or --refiner-precision, not both"
        )
    return RefinerOption(
        enabled=False if arguments.no_refiner else (True if arguments.refiner else None),
        path=arguments.refiner,
        flip_test=arguments.refiner_flip_test is not False,
        precision=arguments.refiner_precision,
    )


def _profile_model(arguments: argparse.Namespace) -> tuple[Path | None, RefinerOption]:
    """The model file and refiner the --profile's detector settings name (what the detector
    service builds under that profile)."""
    import dataclasses

    from fleetsight.common.errors import ConfigError

    from .backends.loading import RefinerOption
    from .settings import PROFILE_MODELS, NetworkDetectorSettings

    given = [
        flag
        for flag, value in (
            ("--model", arguments.model),
            ("--model-map", arguments.model_map),
            ("--refiner", arguments.refiner),
            ("--no-refiner", arguments.no_refiner or None),
            ("--refiner-precision", None if arguments.refiner_precision == "float32" else 1),
        )
        if value is not None
    ]
    if given:
        raise ConfigError(
            f"--profile {arguments.profile} chooses the model and refiner itself; drop "
            f"{', '.join(given)}"
        )
    settings = NetworkDetectorSettings.model_validate(PROFILE_MODELS[arguments.profile])
    refiner = RefinerOption.from_settings(settings)
    if arguments.refiner_flip_test is False:
        refiner = dataclasses.replace(refiner, flip_test=False)
    if settings.backend == "torch":
        return (Path(settings.weights) if settings.weights else None), refiner
    from .export_onnx import export_shipped_to_cache

    return export_shipped_to_cache(refiner.precision == "int8"), refiner


def _export(arguments: argparse.Namespace) -> int:
    from .export_onnx import export_onnx

    report = export_onnx(arguments.model, arguments.out)
    print(
        f"wrote {report.path} ({report.size_bytes / 1e6:.1f} MB); ONNX Runtime vs torch max "
        f"|difference| {report.max_abs_difference:.2e}"
    )
    if not arguments.no_refiner:
        from .export_onnx import export_refiner_onnx
        from .refiner.metadata import DEFAULT_REFINER_PATH
        from .refiner.onnx_refiner import ONNX_REFINER_NAME

        source = arguments.refiner or DEFAULT_REFINER_PATH
        target = arguments.refiner_out or report.path.parent / ONNX_REFINER_NAME
        difference = export_refiner_onnx(source, target)
        print(
            f"wrote {target} ({target.stat().st_size / 1e6:.1f} MB); ONNX Runtime vs torch max "
            f"|difference| {difference:.2e}"
        )
        if arguments.int8:
            from .onnx_cache import REFINER_INT8_ONNX_NAME
            from .train.quantize import quantize_refiner

            quantized = quantize_refiner(
                target, report.path, target.parent / REFINER_INT8_ONNX_NAME
            )
            print(f"wrote {quantized} ({quantized.stat().st_size / 1e6:.1f} MB), INT8")
    return 0


def _evaluate(arguments: argparse.Namespace) -> int:
    from fleetsight.common.errors import ConfigError

    from .evaluation.run import EvaluatedModel, run_evaluation, run_labelled_evaluation

    if not 0.0 <= arguments.score_threshold <= 1.0:
        raise ConfigError(f"--score-threshold {arguments.score_threshold}: must lie in [0, 1]")
    if (arguments.coco is None) != (arguments.images is None):
        raise ConfigError("--coco LABELS.json and --images DIR go together")
    if arguments.seeds and arguments.tuning_seeds:
        raise ConfigError(
            "give --seeds (evaluation) or --tuning-seeds (choosing settings), not both"
        )
    if arguments.coco is not None and (
        arguments.seeds or arguments.tuning_seeds or arguments.frames
    ):
        raise ConfigError(
            "--seeds, --tuning-seeds and --frames apply to arena sequences, not to a --coco set"
        )
    path, refiner = (
        _profile_model(arguments)
        if arguments.profile
        else (
            arguments.model,
            _refiner_option(arguments),
        )
    )
    model = EvaluatedModel(
        path, arguments.model_map, arguments.threads, refiner, arguments.score_threshold
    )
    if arguments.coco is not None:
        return run_labelled_evaluation(model, arguments.coco, arguments.images, arguments.json)
    return run_evaluation(
        model,
        arguments.tuning_seeds or arguments.seeds,
        arguments.frames,
        arguments.json,
        tuning=arguments.tuning_seeds is not None,
    )


def _bench(arguments: argparse.Namespace) -> int:
    from .evaluation.bench import BenchTiming
    from .evaluation.run import BenchedModels, run_bench

    benched = BenchedModels(
        arguments.weights,
        tuple(arguments.model or ()),
        arguments.model_map,
        arguments.threads,
        _refiner_option(arguments),
        reference=not arguments.no_reference,
    )
    timing = BenchTiming(arguments.iterations, arguments.warmup, arguments.seconds)
    return run_bench(benched, timing, arguments.json)
