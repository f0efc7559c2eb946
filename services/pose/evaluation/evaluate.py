"""`fleetsight eval pose`: PnP-FT on arena sequences at three camera heights, per keypoint source.

Variants (keypoint source x estimator settings):
  true_keypoints_1px                 true keypoints + N(0, 1 px), default PnPFTSettings (the solver's limit)
  true_keypoints_1px_ground_plane    the same with the ground-plane prior on
  true_keypoints_1px_depth           the same with aligned depth (renders every frame: slower)
  detector                           the trained detector's keypoints: present only once a detector
                                     source is passed in (none exists yet)
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Iterable

from tqdm import tqdm

from fleetsight.arena.seeds import require_evaluation_seed
from fleetsight.pose.pnp_ft import PnPFT, PnPFTSettings

from .report import failure_reasons, markdown_tables, plot_errors_over_time, summarize
from .scenarios import HEIGHTS_M, PoseRecord, run_sequence, scenarios
from .sources import KeypointSource, TrueKeypointSource

DEFAULT_SEEDS = (10_000, 10_001)
VARIANTS = ("true_keypoints_1px", "true_keypoints_1px_ground_plane", "true_keypoints_1px_depth")
DEFAULT_VARIANTS = ("true_keypoints_1px", "true_keypoints_1px_ground_plane")


def _variant_settings(variant: str) -> tuple[PnPFTSettings, bool]:
    """(estimator settings, whether the variant needs rendered depth)."""
    ground = variant.endswith("_ground_plane")
    return PnPFTSettings.model_validate({"ground_plane": {"enabled": ground}}), variant.endswith("_depth")


def evaluate_pose(seeds: Iterable[int] = DEFAULT_SEEDS, variants: Iterable[str] = DEFAULT_VARIANTS,
                  frames: int = 150, stride: int = 3, heights: tuple[float, ...] = HEIGHTS_M,
                  detector_source: KeypointSource | None = None) -> tuple[dict, dict[str, list[PoseRecord]]]:
    """(the issue's JSON document, the per-pose records by variant)."""
    seeds = [require_evaluation_seed(seed) for seed in seeds]
    plan = [(variant, *_variant_settings(variant)) for variant in variants]
    if detector_source is not None:
        plan.append(("detector", PnPFTSettings(), False))
    records: dict[str, list[PoseRecord]] = {variant: [] for variant, _, _ in plan}
    jobs = [(variant, settings, depth, scenario, seed) for variant, settings, depth in plan
            for scenario in scenarios(heights) for seed in seeds]
    for variant, settings, depth, scenario, seed in tqdm(jobs, desc="eval pose", unit="sequence"):
        source = detector_source if variant == "detector" else TrueKeypointSource(1.0, seed=seed)
        estimator = PnPFT(settings, seed=seed)
        records[variant].extend(run_sequence(scenario, seed, source, estimator, frames, stride, depth))
    document = {"seeds": seeds, "frames": frames, "stride": stride, "by_height": summarize(records),
                "failures": {variant: failure_reasons(rows) for variant, rows in records.items()}}
    return document, records


def run_eval_command(seeds: list[int], variants: list[str], frames: int, stride: int, json_path: Path | None,
                     plot_path: Path | None) -> int:
    document, records = evaluate_pose(seeds, variants, frames, stride)
    for variant in records:
        print(markdown_tables(document["by_height"], variant), end="\n\n")
    print("no detector source yet: the 'detector' entry appears once a trained detector is passed in")
    if json_path is not None:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(json.dumps(document, indent=2) + "\n")
        print(f"wrote {json_path}")
    if plot_path is not None:
        print(f"wrote {plot_errors_over_time(records, plot_path)}")
    return 0
