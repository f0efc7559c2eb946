"""`fleetsight eval tracking --arena`: rendered arena sequences through the real perception chain.

Per evaluation seed: render a sequence of look-alike robots (the scenario: a 5-robot formation,
fast erratic robots, or a crowd of 20), turn each frame's pixels into detections (the keypoint
network) and poses (PnP-FT with the sim camera's calibration), and keep the simulator's truth only
as the MOT ground truth. Perception runs once per frame (and, with a cache folder, once per seed
and code version: perception.py); each gap n then tracks every n-th frame:

* `deepsort` and `glomot` track the poses on the floor (world space, as the tracker service does)
  and report each confirmed track as the box of its robot type's mesh projected at the track's
  pose;
* the peers track the detector's boxes.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from fleetsight.common.arguments import integer_list
from fleetsight.proto.messages import Transform

from ..deepsort.observation import Observation, build_observations
from ..deepsort.tracker import DeepSortTracker
from ..glomot.network import load_weights
from ..glomot.tracker import GlomotTracker
from .harness import GapResult, TrackerFactory, evaluate_gap
from .mot import apply_protocol
from .perception import PerceivedSequence
from .perception import PerceptionChain as PerceptionChain  # re-exported: it lived here before
from .perception import perceive as perceive_config
from .scoring import score
from .settings import DeepSortBenchmarkSettings

ARENA_FRAMES = 1000
ARENA_FPS = 30.0
DEFAULT_ARENA_SEEDS = (10100, 10101)


def parse_seeds(text: str, tuning: bool = False) -> list[int]:
    """'10100,10101' -> [10100, 10101]; evaluation seeds (>= 10000), or with tuning training
    seeds."""
    from fleetsight.arena.seeds import require_evaluation_seed, require_training_seed

    check = require_training_seed if tuning else require_evaluation_seed
    return [
        check(seed)
        for seed in integer_list(text, "--tuning-seeds" if tuning else "--seeds", minimum=None)
    ]


ARENA_SCENARIOS = ("default", "fast", "crowded")
WORLD_TRACKERS = ("deepsort", "glomot")
"""The trackers the harness runs on the floor poses; every other one tracks the detector's
boxes."""


def arena_config(seed: int, scenario: str = "default") -> dict[str, Any]:
    """The benchmark's scene, looking straight down, 30 fps. default: 5 look-alike robots in a
    double-column formation whose leader drives a figure-eight (the columns pass close to each
    other where the path crosses), camera 2 m up; fast: 5 robots driving on their own, fast and
    erratically (fleetsight.arena.settings.FAST_ERRATIC_MOTION: up to 2 m/s, 3 rad/s turns, stops
    and reversals), camera 2 m up; crowded: 20 robots driving on their own at up to 1.5 m/s,
    crossing, passing close, leaving and re-entering the view (CROWDED_MOTION), camera 2.5 m up."""
    from fleetsight.arena.settings import CROWDED_MOTION, FAST_ERRATIC_MOTION

    if scenario not in ARENA_SCENARIOS:
        raise ValueError(
            f"unknown arena scenario {scenario!r}: one of {', '.join(ARENA_SCENARIOS)}"
        )
    height_m = 2.0
    motion: dict[str, Any]
    if scenario == "fast":
        motion = FAST_ERRATIC_MOTION.model_dump()
    elif scenario == "crowded":
        motion, height_m = CROWDED_MOTION.model_dump(), 2.5
    else:
        motion = {
            "mode": "formation",
            "robots": 5,
            "formation": {"leader_path": "figure_eight", "path_scale": 0.5},
        }
    return {"seed": seed, "fps": ARENA_FPS, "camera": {"height_m": height_m}, "motion": motion}


def perceive(
    seed: int,
    frames: int = ARENA_FRAMES,
    model_path: str | None = None,
    scenario: str = "default",
    cache_dir: Path | None = None,
) -> PerceivedSequence:
    """Render and perceive one scenario's sequence (the slow part: once per seed, or once per
    seed and code version with cache_dir); seeds come checked from parse_seeds (evaluation
    seeds, or training seeds for tuning)."""
    return perceive_config(arena_config(seed, scenario), frames, model_path, cache_dir)


def world_tracker_factory(
    name: str, settings: DeepSortBenchmarkSettings
) -> Callable[[], DeepSortTracker | GlomotTracker]:
    """A fresh tracker on the floor per sequence: DeepSORT or GLoMOT in world space (GLoMOT's
    weights are loaded once, here, so a bad file fails before any rendering)."""
    if name == "deepsort":
        deepsort = settings.tracker.model_copy(update={"state_space": "world"})
        return lambda: DeepSortTracker(deepsort)
    if name == "glomot":
        glomot = settings.glomot.model_copy(update={"state_space": "world"})
        model = load_weights(glomot.weights)
        return lambda: GlomotTracker(glomot, model=model)
    raise ValueError(f"{name!r} does not track on the floor: one of {', '.join(WORLD_TRACKERS)}")


def evaluate_world_gap(
    perceived: list[PerceivedSequence],
    gap: int,
    make_tracker: Callable[[], DeepSortTracker | GlomotTracker],
) -> GapResult:
    """A floor tracker (world_tracker_factory) over every n-th frame of each sequence, scored
    together: the frame's poses in, the confirmed tracks matched this frame out, each as its
    robot's projected box."""
    selected, outputs = [], {}
    for item in perceived:
        sequence = apply_protocol(item.sequence, "all", gap)
        tracker = make_tracker()
        rows = []
        for number, frame in enumerate(item.frames[::gap], start=1):
            observations, _ = build_observations(frame.poses, Observation.from_pose)
            result = tracker.step(
                number, (number - 1) * gap / item.sequence.frame_rate, observations
            )
            for track in result.tracks:
                if track.state != "confirmed" or track.time_since_update != 0 or track.pose is None:
                    continue
                box = item.project_box(track.class_id, _pose_matrix(track.pose))
                if box is not None:
                    rows.append(
                        [number, track.track_id, box[0], box[1], box[2] - box[0], box[3] - box[1]]
                    )
        selected.append(sequence)
        outputs[sequence.name] = np.array(rows, dtype=float).reshape(-1, 6)
    return GapResult(gap, score(selected, outputs), len(selected), sum(s.length for s in selected))


def evaluate_box_gap(
    perceived: list[PerceivedSequence], gap: int, make_tracker: TrackerFactory
) -> GapResult:
    """A box tracker (a peer, or DeepSORT on image boxes) on the detector's boxes."""
    return evaluate_gap(make_tracker, [item.sequence for item in perceived], "all", gap)


def _pose_matrix(transform: Transform) -> np.ndarray:
    from fleetsight.common.geometry import rotation_from_quaternion
    from fleetsight.common.geometry import transform as make_transform

    return make_transform(
        rotation_from_quaternion(transform.rotation_xyzw), transform.translation_m
    )
