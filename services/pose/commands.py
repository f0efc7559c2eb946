"""Pose commands: `eval pose`, `bench pose`, `bench pnp-ft`, `calibrate intrinsics`,
`calibrate world`."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from fleetsight.cli import CommandRegistry


def _int_list(text: str) -> list[int]:
    try:
        return [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated integers, got {text!r}"
        ) from None


def _name_list(text: str) -> list[str]:
    return [part.strip() for part in text.split(",") if part.strip()]


def register(registry: CommandRegistry) -> None:
    evaluate = registry.noun(
        "eval", "pose", help="pose errors per axis on arena sequences at 0.5/1.5/2.5 m"
    )
    evaluate.add_argument(
        "--seeds",
        type=_int_list,
        default=[10_000, 10_001, 10_002, 10_003, 10_004],
        help="evaluation seeds (>= 10000; default 10000-10004)",
    )
    evaluate.add_argument(
        "--tuning-seeds",
        type=_int_list,
        help="training-range seeds (< 10000) instead, for choosing settings and diagnosing",
    )
    evaluate.add_argument(
        "--variants",
        type=_name_list,
        default=["true_keypoints_1px", "true_keypoints_1px_free", "detector", "detector_free"],
        help="comma-separated: true_keypoints_1px, true_keypoints_1px_free (ground-plane prior "
        "off), true_keypoints_1px_depth, detector, detector_free (default: all but depth)",
    )
    evaluate.add_argument(
        "--model", type=Path, help="detector weights for the detector variants (default: shipped)"
    )
    evaluate.add_argument(
        "--profile",
        choices=("accurate", "fast"),
        help="the detector a config profile serves, for the detector variants (fast: the shipped "
        "weights under ONNX Runtime, exported into the cache first; default: torch, as accurate)",
    )
    evaluate.add_argument("--frames", type=int, default=150, help="frames per sequence (30 fps)")
    evaluate.add_argument("--stride", type=int, default=3, help="evaluate every n-th frame")
    evaluate.add_argument("--json", type=Path, help="write the results to this file")
    evaluate.add_argument("--plot", type=Path, help="write the error-over-time PNG here")
    evaluate.set_defaults(handler=_eval_pose)

    for name, text in (
        ("pose", "PnP solvers: accuracy vs speed on training seeds"),
        ("pnp-ft", "PnP-FT's alpha, beta, sigma, tau on training seeds with planted outliers"),
    ):
        bench = registry.noun("bench", name, help=text)
        bench.add_argument(
            "--seeds", type=_int_list, default=[1, 2], help="training seeds (< 10000)"
        )
        bench.add_argument("--frames", type=int, default=90)
        bench.add_argument("--stride", type=int, default=6)
        bench.add_argument("--json", type=Path, help="write the rows to this file")
        if name == "pose":
            bench.add_argument(
                "--robots",
                type=_int_list,
                default=[1, 5, 20],
                help="frame-cost rows: CPU ms per frame with this many robots, the frame solved "
                "together and one detection at a time (empty: none)",
            )
        if name == "pnp-ft":
            bench.add_argument(
                "--keypoints",
                choices=["detector_like", "detector"],
                default="detector_like",
                help="true keypoints with planted failures (default), or the shipped detector's",
            )
        bench.set_defaults(handler=_bench_solvers if name == "pose" else _bench_pnp_ft)

    from .calibration.commands import register_calibration

    register_calibration(registry)


def _eval_pose(arguments: argparse.Namespace) -> int:
    from fleetsight.common.errors import ConfigError

    from .evaluation.evaluate import VARIANTS, run_eval_command

    unknown = sorted(set(arguments.variants) - set(VARIANTS))
    if unknown:
        raise ConfigError(f"unknown variants {unknown}; known: {list(VARIANTS)}")
    if arguments.profile is not None and arguments.model is not None:
        raise ConfigError(
            f"--profile {arguments.profile} chooses the detector itself; drop --model"
        )
    tuning = arguments.tuning_seeds is not None
    return run_eval_command(
        arguments.tuning_seeds if tuning else arguments.seeds,
        arguments.variants,
        arguments.frames,
        arguments.stride,
        arguments.json,
        arguments.plot,
        arguments.model,
        tuning=tuning,
        profile=arguments.profile,
    )


def _print_rows(rows: list[dict[str, Any]], json_path: Path | None) -> None:
    from tabulate import tabulate

    print(tabulate(rows, headers="keys", floatfmt=".3f", tablefmt="github"))
    _print_rows_json(rows, json_path)


def _print_rows_json(rows: list[dict[str, Any]], json_path: Path | None) -> None:
    if json_path is not None:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(json.dumps(rows, indent=2) + "\n")
        print(f"wrote {json_path}")


def _bench_solvers(arguments: argparse.Namespace) -> int:
    from .evaluation.benchmark import DETECTOR_LIKE, bench_solvers
    from .evaluation.frame_cost import frame_cost_rows

    seeds = tuple(arguments.seeds)
    rows = bench_solvers(seeds, arguments.frames, arguments.stride)
    _print_rows(rows, None)
    cost = frame_cost_rows(
        seeds, tuple(arguments.robots), arguments.frames, arguments.stride, DETECTOR_LIKE
    )
    if cost:
        print()
        _print_rows(
            [{k: v for k, v in row.items() if k not in ("solver", "ransac")} for row in cost],
            None,
        )
    _print_rows_json(rows + cost, arguments.json)
    return 0


def _bench_pnp_ft(arguments: argparse.Namespace) -> int:
    from .evaluation.benchmark import tune_pnp_ft

    rows = tune_pnp_ft(
        tuple(arguments.seeds), arguments.frames, arguments.stride, arguments.keypoints
    )
    rows.sort(key=lambda row: row["position_mm"] + 100 * row["missed"])
    _print_rows(rows, arguments.json)
    return 0
