"""`fleetsight eval tracking --arena`: rendered arena sequences through the real perception chain.

Per evaluation seed: render a 5-robot formation sequence (close passes and occlusions among
look-alike robots), turn each frame's pixels into detections (the keypoint network) and poses
(PnP-FT with the sim camera's calibration), and keep the simulator's truth only as the MOT ground
truth. Perception runs once per frame; each gap n then tracks every n-th frame:

* `deepsort` tracks the poses on the floor (world space, as the tracker service does) and reports
  each confirmed track as the box of its robot type's mesh projected at the track's pose;
* the peers (and `--tracker deepsort-image`) track the detector's boxes.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from tqdm import tqdm

from fleetsight.common.arguments import integer_list
from fleetsight.proto.messages import Pose, Transform

from ..deepsort.observation import Observation, build_observations
from ..deepsort.settings import DeepSortSettings
from ..deepsort.tracker import DeepSortTracker
from .harness import GapResult, TrackerFactory, evaluate_gap
from .mot import MotSequence, apply_protocol
from .scoring import score

if TYPE_CHECKING:
    from fleetsight.arena.scene import Arena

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


@dataclass(frozen=True)
class PerceivedFrame:
    """One frame's perception: detection boxes (N, 4) px, scores (N,), and the poses solved."""

    boxes_xyxy: np.ndarray
    scores: np.ndarray
    poses: list[Pose]


ARENA_SCENARIOS = ("default", "fast")


def arena_config(seed: int, scenario: str = "default") -> dict[str, Any]:
    """The benchmark's scene, camera 2 m up looking down, 30 fps. default: 5 look-alike robots in a
    double-column formation whose leader drives a figure-eight (the columns pass close to each
    other where the path crosses); fast: 5 robots driving on their own, fast and erratically
    (fleetsight.arena.settings.FAST_ERRATIC_MOTION: up to 2 m/s, 3 rad/s turns, stops and
    reversals)."""
    from fleetsight.arena.settings import FAST_ERRATIC_MOTION

    if scenario not in ARENA_SCENARIOS:
        raise ValueError(
            f"unknown arena scenario {scenario!r}: one of {', '.join(ARENA_SCENARIOS)}"
        )
    motion: dict[str, Any] = (
        FAST_ERRATIC_MOTION.model_dump()
        if scenario == "fast"
        else {
            "mode": "formation",
            "robots": 5,
            "formation": {"leader_path": "figure_eight", "path_scale": 0.5},
        }
    )
    return {"seed": seed, "fps": ARENA_FPS, "camera": {"height_m": 2.0}, "motion": motion}


class PerceptionChain:
    """Pixels -> keypoint network -> PnP-FT, as the detector and pose services run them."""

    def __init__(self, arena: Arena, model_path: str | None = None) -> None:
        from fleetsight.common.pinhole import calibration_of
        from fleetsight.detector.backends.loading import detector_for
        from fleetsight.detector.backends.torch_backend import TorchBackend
        from fleetsight.pose.pnp_ft import PnPFT

        # One thread: two contend with the rendering on a small machine (docs/tracker.md,
        # "fleetsight eval tracking", --arena).
        self._detector = detector_for(TorchBackend(model_path, threads=1))
        self._pose = PnPFT()
        self._calibration = calibration_of(arena.camera)

    def __call__(self, image_bgr: np.ndarray) -> PerceivedFrame:
        detections = self._detector.detect([image_bgr])[0]
        poses = [
            self._pose.estimate(d, self._calibration, detection_index=i)
            for i, d in enumerate(detections)
        ]
        return PerceivedFrame(
            boxes_xyxy=np.array([d.box_xyxy for d in detections], dtype=float).reshape(-1, 4),
            scores=np.array([d.score for d in detections], dtype=float),
            poses=[p for p in poses if isinstance(p, Pose)],
        )


@dataclass(frozen=True)
class PerceivedSequence:
    """A rendered sequence: its MOT ground truth and detections (full rate) and every frame's
    poses."""

    sequence: MotSequence
    frames: list[PerceivedFrame]
    project_box: Callable[[int, np.ndarray], np.ndarray | None]


def perceive(
    seed: int,
    frames: int = ARENA_FRAMES,
    model_path: str | None = None,
    scenario: str = "default",
) -> PerceivedSequence:
    """Render and perceive one sequence (the slow part: once per seed); seeds come checked from
    parse_seeds (evaluation seeds, or training seeds for tuning)."""
    from fleetsight.arena.export import mot_lines
    from fleetsight.arena.scene import Arena

    arena = Arena.from_config(arena_config(seed, scenario))
    chain = PerceptionChain(arena, model_path)
    gt_rows, detection_rows, perceived = [], [], []
    for index in tqdm(range(frames), desc=f"arena seed {seed}", unit="frame", file=sys.stderr):
        image, _, truth = arena.render(index)
        frame = chain(image)
        perceived.append(frame)
        gt_rows += [[float(v) for v in line.split(",")] for line in mot_lines(truth, index + 1)]
        for box, box_score in zip(frame.boxes_xyxy, frame.scores, strict=True):
            detection_rows.append(
                [index + 1, -1, box[0], box[1], box[2] - box[0], box[3] - box[1], box_score]
            )
    sequence = MotSequence(
        name=f"arena-{seed}",
        frame_rate=arena.fps,
        length=frames,
        width=arena.camera.width,
        height=arena.camera.height,
        gt=np.array(gt_rows, dtype=float).reshape(-1, 9),
        detections=np.array(detection_rows, dtype=float).reshape(-1, 7),
    )
    return PerceivedSequence(sequence, perceived, _box_projector(arena))


def evaluate_world_gap(
    perceived: list[PerceivedSequence], gap: int, settings: DeepSortSettings
) -> GapResult:
    """DeepSORT on the floor over every n-th frame of each sequence, scored together."""
    world = settings.model_copy(update={"state_space": "world"})
    selected, outputs = [], {}
    for item in perceived:
        sequence = apply_protocol(item.sequence, "all", gap)
        tracker = DeepSortTracker(world)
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


def _box_projector(arena: Arena) -> Callable[[int, np.ndarray], np.ndarray | None]:
    """(class id, T_world_robot (4, 4)) -> the mesh's image box [x1, y1, x2, y2] clipped, or
    None."""
    from fleetsight.arena.models import build_robot_models

    models = {model.class_id: model for model in build_robot_models(arena.registry).values()}
    camera = arena.camera

    def project(class_id: int, world_from_robot: np.ndarray) -> np.ndarray | None:
        model = models.get(class_id)
        if model is None:
            return None
        vertices = model.vertices @ world_from_robot[:3, :3].T + world_from_robot[:3, 3]
        pixels, depth = camera.project(vertices)
        pixels = pixels[depth > 0]
        if not len(pixels):
            return None
        low = np.clip(pixels.min(axis=0), 0, [camera.width, camera.height])
        high = np.clip(pixels.max(axis=0), 0, [camera.width, camera.height])
        return None if np.any(high - low < 1) else np.concatenate([low, high])

    return project


def _pose_matrix(transform: Transform) -> np.ndarray:
    from fleetsight.common.geometry import rotation_from_quaternion
    from fleetsight.common.geometry import transform as make_transform

    return make_transform(
        rotation_from_quaternion(transform.rotation_xyzw), transform.translation_m
    )
