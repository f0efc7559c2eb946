"""`fleetsight bench pose` (solvers: accuracy vs speed) and `fleetsight bench pnp-ft` (alpha, beta,
sigma, tau), both on training seeds (< 10,000): with true keypoints + noise and planted failures, or
(`--keypoints detector`) with the shipped detector's keypoints from the rendered pixels."""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from tqdm import tqdm

from fleetsight.arena.scene import Arena
from fleetsight.arena.seeds import require_training_seed
from fleetsight.arena.truth import RobotTruth
from fleetsight.common.calibration import CameraCalibration
from fleetsight.common.calibration_file import calibration_from_dict
from fleetsight.pose.pnp_ft import PnPFT
from fleetsight.pose.settings import PnPFTSettings
from fleetsight.pose.solvers import SOLVER_NAMES
from fleetsight.proto.messages import Detection, Pose

from .metrics import pose_errors
from .scenarios import scenarios
from .sources import Corruption, KeypointSource, TrueKeypointSource

DEFAULT_TRAINING_SEEDS = (1, 2)
DETECTOR_LIKE = Corruption(outlier_probability=0.08, occluded_offset_px=(3.0, 15.0))


@dataclass(frozen=True)
class Case:
    """One detection PnP-FT is scored on, the robot it shows, the camera that saw it, and which
    frame it is in (a frame's detections are solved together, as the pose service does)."""

    detection: Detection
    truth: RobotTruth
    calibration: CameraCalibration
    frame: int = 0


def benchmark_cases(
    seeds: tuple[int, ...], frames: int, stride: int, corruption: Corruption, noise_px: float = 1.0
) -> list[Case]:
    """True keypoints + noise and planted failures on the circle and formation sequences at every
    height, on training seeds."""
    return _cases(
        seeds, frames, stride, lambda seed: TrueKeypointSource(noise_px, corruption, seed=seed)
    )


def detector_cases(seeds: tuple[int, ...], frames: int, stride: int) -> list[Case]:
    """The same sequences through the shipped detector (robots it misses are left out: PnP-FT never
    sees them)."""
    from .evaluate import shipped_detector_source

    source = shipped_detector_source()
    return _cases(seeds, frames, stride, lambda seed: source)


def _cases(
    seeds: tuple[int, ...],
    frames: int,
    stride: int,
    source_for_seed: Callable[[int], KeypointSource],
) -> list[Case]:
    cases: list[Case] = []
    frame_number = 0
    for seed in (require_training_seed(s) for s in seeds):
        source = source_for_seed(seed)
        for scenario in scenarios():
            arena = Arena.from_config(scenario.arena_config(seed, depth=False))
            calibration = calibration_from_dict(arena.camera.to_dict())
            for frame_index in range(0, frames, stride):
                image, _, truth = (
                    arena.render(frame_index)
                    if source.needs_image
                    else (None, None, arena.truth(frame_index))
                )
                frame_number += 1
                cases += [
                    Case(d.detection, d.truth, calibration, frame_number)
                    for d in source.detections(image, truth)
                    if d.detection is not None
                ]
    return cases


def score(settings: PnPFTSettings, cases: list[Case]) -> dict[str, float]:
    """Mean position error (mm, per axis averaged), mean angle error (deg), max position error (mm),
    missed fraction and mean milliseconds per detection."""
    estimator = PnPFT(settings)
    errors, missed = [], 0
    start = time.perf_counter()
    results = [
        result
        for frame in _frames(cases)
        for result in estimator.estimate_frame([c.detection for c in frame], frame[0].calibration)
    ]
    elapsed_ms = (time.perf_counter() - start) * 1000 / max(len(cases), 1)
    for result, case in zip(results, cases, strict=True):
        if isinstance(result, Pose):
            errors.append(pose_errors(result, case.truth.T_world_robot))
        else:
            missed += 1
    table = np.array(errors).reshape(-1, 6)
    return {
        "position_mm": float(table[:, :3].mean() * 1000),
        "angle_deg": float(table[:, 3:].mean()),
        "max_position_mm": float(table[:, :3].max() * 1000),
        "missed": missed / max(len(cases), 1),
        "ms_per_detection": elapsed_ms,
        "detections": len(cases),
    }


def _frames(cases: list[Case]) -> list[list[Case]]:
    """The cases grouped by frame, in order."""
    frames: list[list[Case]] = []
    for case in cases:
        if frames and frames[-1][-1].frame == case.frame:
            frames[-1].append(case)
        else:
            frames.append([case])
    return frames


def bench_solvers(seeds: tuple[int, ...], frames: int, stride: int) -> list[dict[str, Any]]:
    """Each solver, with and without RANSAC, on clean and on detector-like keypoints."""
    suites = {
        "clean": benchmark_cases(seeds, frames, stride, Corruption()),
        "detector_like": benchmark_cases(seeds, frames, stride, DETECTOR_LIKE),
    }
    rows = []
    for solver, ransac in tqdm(
        list(itertools.product(SOLVER_NAMES, (False, True))), desc="bench pose"
    ):
        if solver == "ippe":
            continue  # planar only: the robots' keypoints are not coplanar
        settings = PnPFTSettings(solver=solver, ransac=ransac)
        for suite, cases in suites.items():
            rows.append(
                {"solver": solver, "ransac": ransac, "keypoints": suite, **score(settings, cases)}
            )
    return rows


def tune_pnp_ft(
    seeds: tuple[int, ...], frames: int, stride: int, keypoints: str = "detector_like"
) -> list[dict[str, Any]]:
    """Grid over alpha (beta = 1 - alpha), sigma_fraction and tau, plus the S-only control, on
    detector-like true keypoints or (keypoints="detector") the shipped detector's."""
    cases = (
        detector_cases(seeds, frames, stride)
        if keypoints == "detector"
        else benchmark_cases(seeds, frames, stride, DETECTOR_LIKE)
    )
    grid = [
        dict(alpha=a, beta=round(1 - a, 3), sigma_fraction=s, tau=t)
        for a, s, t in itertools.product((0.3, 0.5, 0.7), (0.02, 0.04, 0.08), (0.5, 0.6, 0.7))
    ]
    grid.append(dict(alpha=1.0, beta=0.0, sigma_fraction=0.05, tau=0.5))  # S only: no geometry
    rows = []
    for parameters in tqdm(grid, desc="bench pnp-ft"):
        rows.append(
            {**parameters, "keypoints": keypoints, **score(PnPFTSettings(**parameters), cases)}
        )
    return rows
