"""`fleetsight bench tracker`: milliseconds per update for 10, 50, 200 objects, ours beside peers.

Every tracker sees the same synthetic frames: N pedestrians-sized boxes on a random walk in a
1920x1080 image, 5 % of them missed per frame, one false positive per frame, all at 30 fps. The
time is one call of the harness's BoxTracker.update (boxes and scores in, boxes and IDs out), so
our wrapping into Observations and the peers' wrapping into sv.Detections are both counted.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from fleetsight.common.arguments import integer_list
from fleetsight.common.errors import ConfigError

from .evaluation.box_trackers import TRACKER_NAMES, make_box_tracker
from .evaluation.report import write_json
from .peers import PeerUnavailable

FRAME_RATE = 30.0
WARM_UP_FRAMES = 20
IMAGE_SIZE = np.array([1920.0, 1080.0])


def synthetic_frames(
    objects: int, frames: int, seed: int = 0
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per frame: boxes (n, 4) [x1, y1, x2, y2] pixels and scores (n,)."""
    rng = np.random.default_rng(seed)
    size = np.stack([rng.uniform(30, 60, objects), rng.uniform(80, 160, objects)], axis=1)
    centre = rng.uniform(0, 1, (objects, 2)) * IMAGE_SIZE
    velocity = rng.normal(0, 3, (objects, 2))  # pixels per frame
    sequence = []
    for _ in range(frames):
        centre = centre + velocity + rng.normal(0, 0.5, centre.shape)
        seen = rng.uniform(size=objects) > 0.05
        boxes = np.hstack([centre - size / 2, centre + size / 2])[seen]
        ghost_centre = rng.uniform(0, 1, 2) * IMAGE_SIZE
        ghost = np.concatenate([ghost_centre - [20, 50], ghost_centre + [20, 50]])[None]
        scores = np.concatenate([rng.uniform(0.6, 1.0, len(boxes)), [0.55]])
        sequence.append((np.vstack([boxes, ghost]), scores))
    return sequence


def time_tracker(name: str, frames: list[tuple[np.ndarray, np.ndarray]]) -> list[float]:
    """Milliseconds per update after the warm-up frames."""
    tracker = make_box_tracker(name, FRAME_RATE)
    timings = []
    for index, (boxes, scores) in enumerate(frames):
        start = time.perf_counter()
        tracker.update(boxes, scores)
        if index >= WARM_UP_FRAMES:
            timings.append(1000 * (time.perf_counter() - start))
    return timings


def run_bench(arguments: argparse.Namespace) -> int:
    counts = _integers(arguments.objects, "--objects")
    names = [n.strip() for n in arguments.trackers.split(",") if n.strip()]
    unknown = [n for n in names if n not in TRACKER_NAMES]
    if unknown or not names or arguments.frames < 1:
        raise ConfigError(
            f"--trackers takes names from {', '.join(TRACKER_NAMES)} and --frames >= 1 "
            f"(got {unknown or names})"
        )
    runs = []
    for count in counts:
        frames = synthetic_frames(count, arguments.frames + WARM_UP_FRAMES)
        for name in names:
            try:
                timings = time_tracker(name, frames)
            except PeerUnavailable as missing:
                print(f"skipped {name}: {missing}", file=sys.stderr)
                continue
            runs.append(
                {
                    "tracker": name,
                    "objects": count,
                    "median_ms": round(float(np.median(timings)), 3),
                    "p90_ms": round(float(np.percentile(timings, 90)), 3),
                }
            )
    print("| tracker | objects | median ms | p90 ms |\n|---|---|---|---|")
    for run in runs:
        print(
            f"| {run['tracker']} | {run['objects']} | {run['median_ms']:.3f} "
            f"| {run['p90_ms']:.3f} |"
        )
    if arguments.json is not None:
        write_json({"runs": runs}, arguments.json)
    return 0


def _integers(text: str, flag: str) -> list[int]:
    return integer_list(text, flag)
