"""The arena harness's perception: render a sequence, run the real chain on its pixels, cache it.

Pixels -> keypoint network -> PnP-FT, as the detector and pose services run them; the simulator's
truth is kept only as the MOT ground truth. Perception is the slow part (20 robots at 2.5 m take
minutes per 1000 frames on a small CPU), so `perceive` can keep what it computed in a cache
folder: one file per sequence, named by a key over the arena config, the frame count, the
detector weights and the source of every package the chain runs through (the arena, detector,
pose, robots, common and proto packages and this module). Changing any of them changes the key:
a cached sequence is only ever what the current code would perceive.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from tqdm import tqdm

from fleetsight.common.errors import ConfigError
from fleetsight.proto.messages import Pose

from .mot import MotSequence

if TYPE_CHECKING:
    from fleetsight.arena.scene import Arena

CACHE_FORMAT = 1
_CHAIN_PACKAGES = (
    "fleetsight.arena",
    "fleetsight.detector",
    "fleetsight.pose",
    "fleetsight.robots",
    "fleetsight.common",
    "fleetsight.proto",
)


@dataclass(frozen=True)
class PerceivedFrame:
    """One frame's perception: detection boxes (N, 4) px, scores (N,), and the poses solved."""

    boxes_xyxy: np.ndarray
    scores: np.ndarray
    poses: list[Pose]


@dataclass(frozen=True)
class PerceivedSequence:
    """A rendered sequence: its MOT ground truth and detections (full rate) and every frame's
    poses."""

    sequence: MotSequence
    frames: list[PerceivedFrame]
    project_box: Callable[[int, np.ndarray], np.ndarray | None]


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


def perceive(
    config: dict[str, Any],
    frames: int,
    model_path: str | None = None,
    cache_dir: Path | None = None,
) -> PerceivedSequence:
    """Render and perceive the sequence of an arena config (its `seed` names it), or read it
    from cache_dir where this code perceived it before (and write it there after)."""
    from fleetsight.arena.scene import Arena

    arena = Arena.from_config(config)
    path = None
    if cache_dir is not None:
        key = cache_key(config, frames, model_path)
        path = cache_dir / f"arena-{config['seed']}-{frames}-{key}.npz"
        if path.is_file():
            sequence, perceived = _read(path)
            return PerceivedSequence(sequence, perceived, box_projector(arena))
    sequence, perceived = _run_chain(arena, int(config["seed"]), frames, model_path)
    if path is not None:
        _write(path, sequence, perceived)
    return PerceivedSequence(sequence, perceived, box_projector(arena))


def _run_chain(
    arena: Arena, seed: int, frames: int, model_path: str | None
) -> tuple[MotSequence, list[PerceivedFrame]]:
    from fleetsight.arena.export import mot_lines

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
    return sequence, perceived


def cache_key(config: dict[str, Any], frames: int, model_path: str | None) -> str:
    """16 hex digits over everything the perceived sequence depends on (module docstring)."""
    digest = hashlib.sha256()
    digest.update(json.dumps([CACHE_FORMAT, config, frames], sort_keys=True).encode())
    folders = [Path(__file__)]
    for package in _CHAIN_PACKAGES:
        spec = importlib.util.find_spec(package)
        folders += [Path(p) for p in (spec.submodule_search_locations or [])] if spec else []
    if model_path is not None:
        folders.append(Path(model_path))
    for folder in folders:
        files = sorted(folder.rglob("*")) if folder.is_dir() else [folder]
        for file in files:
            if file.is_file() and "__pycache__" not in file.parts:
                digest.update(str(file.relative_to(folder.parent)).encode())
                digest.update(file.read_bytes())
    return digest.hexdigest()[:16]


def _write(path: Path, sequence: MotSequence, frames: list[PerceivedFrame]) -> None:
    """One .npz, written beside and renamed (a run stopped halfway leaves no cache entry)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    counts = np.array([len(f.scores) for f in frames], dtype=np.int64)
    poses = [[p.model_dump(mode="json") for p in f.poses] for f in frames]
    meta = {
        "name": sequence.name,
        "frame_rate": sequence.frame_rate,
        "length": sequence.length,
        "width": sequence.width,
        "height": sequence.height,
    }
    partial = path.with_suffix(".partial.npz")
    np.savez_compressed(
        partial,
        meta=np.array(json.dumps(meta)),
        gt=sequence.gt,
        detections=sequence.detections,
        counts=counts,
        boxes=np.concatenate([f.boxes_xyxy for f in frames]).reshape(-1, 4),
        scores=np.concatenate([f.scores for f in frames]),
        poses=np.array(json.dumps(poses)),
    )
    partial.replace(path)


def _read(path: Path) -> tuple[MotSequence, list[PerceivedFrame]]:
    try:
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
            counts, boxes, scores = data["counts"], data["boxes"], data["scores"]
            poses = json.loads(str(data["poses"]))
            gt, detections = data["gt"], data["detections"]
    except (OSError, KeyError, ValueError) as error:
        raise ConfigError(f"arena cache file {path} is unreadable ({error}): delete it") from error
    ends = np.cumsum(counts)
    frames = [
        PerceivedFrame(
            boxes[end - n : end], scores[end - n : end], [Pose.model_validate(p) for p in items]
        )
        for n, end, items in zip(counts, ends, poses, strict=True)
    ]
    return MotSequence(gt=gt, detections=detections, **meta), frames


def box_projector(arena: Arena) -> Callable[[int, np.ndarray], np.ndarray | None]:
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
