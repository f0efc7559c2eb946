"""Ground-truth exporters: COCO keypoints, MOTChallenge, and a BOP-like pose file.

A sequence folder written by `export_sequence` is laid out as MOTChallenge expects, with the
other formats beside it:

    <out_dir>/img1/000001.png ...    images (MOT frame numbers start at 1)
    <out_dir>/depth/000001.png ...   optional, uint16 mm (RealSense convention, 0 = hole)
    <out_dir>/gt/gt.txt              frame,id,x,y,w,h,1,1,visibility (class 1: TrackEval's target)
    <out_dir>/gt/robot_types.json    MOT id -> robot type and class id (MOT has no column for it)
    <out_dir>/seqinfo.ini
    <out_dir>/annotations_coco.json  COCO keypoints; category_id = class_id + 1 (COCO ids from 1)
    <out_dir>/poses.json             BOP-like: cam_R_m2c (row-major 9), cam_t_m2c (mm), world poses
    <out_dir>/camera.json            calibration dict (Camera.to_dict)
    <out_dir>/sequence.json          the ArenaConfig used, seed, purpose
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from fleetsight.arena.camera import Camera
from fleetsight.arena.scene import Arena
from fleetsight.arena.seeds import ArenaError, require_evaluation_seed, require_training_seed
from fleetsight.arena.settings import ArenaConfig, ExportSettings
from fleetsight.arena.truth import VISIBLE, FrameTruth, RobotTruth
from fleetsight.robots.registry import NUM_KEYPOINTS, RobotRegistry

# OKS falloff per keypoint for pycocotools' COCOeval, which takes one sigma per keypoint
# (`params.kpt_oks_sigmas`, as long as each category's keypoint list; its defaults are the 17 human
# joints'): 0.025 for each of the robots' 22. `fleetsight eval detector` derives its own per robot
# type (detector/evaluation/coco_metrics.py::keypoint_sigmas). Read-only: one array shared by all.
DEFAULT_OKS_SIGMA: np.ndarray = np.full(NUM_KEYPOINTS, 0.025)
DEFAULT_OKS_SIGMA.setflags(write=False)
COCO_CATEGORY_OFFSET = 1

# What an export writes, and all that `overwrite` removes: frames by their numbered names, and the
# ground-truth files by name (anything else in the folder is left alone).
EXPORT_FILES = (
    "gt/gt.txt",
    "gt/robot_types.json",
    "seqinfo.ini",
    "annotations_coco.json",
    "poses.json",
    "camera.json",
    "sequence.json",
)
FRAME_FILES = {"img1": re.compile(r"\d{6}\.(png|jpg)"), "depth": re.compile(r"\d{6}\.png")}


class ExportFolderError(ArenaError):
    """The export's folder holds files already (a previous export's frames would stay beside a
    shorter sequence's, and its seqinfo.ini would not count them)."""


def prepare_export_folder(out: Path, overwrite: bool) -> None:
    """Refuse a non-empty `out`; with `overwrite`, first remove what a previous export wrote there
    (EXPORT_FILES, the numbered frames, then the folders they leave empty), nothing else."""
    if out.exists() and not out.is_dir():
        raise ExportFolderError(f"{out}: not a folder")
    entries = sorted(p.name for p in out.iterdir()) if out.is_dir() else []
    if not entries:
        return
    if not overwrite:
        shown = ", ".join(entries[:3]) + (
            f" and {len(entries) - 3} more" if len(entries) > 3 else ""
        )
        raise ExportFolderError(
            f"{out} is not empty ({shown}): export into a new or empty folder, or pass "
            "--overwrite to replace a previous export there (only the files an export writes "
            "are removed)"
        )
    for name in EXPORT_FILES:
        (out / name).unlink(missing_ok=True)
    for folder, pattern in FRAME_FILES.items():
        if (out / folder).is_dir():
            for frame in (out / folder).iterdir():
                if frame.is_file() and pattern.fullmatch(frame.name):
                    frame.unlink()
    for folder in (*FRAME_FILES, "gt"):
        if (out / folder).is_dir() and not any((out / folder).iterdir()):
            (out / folder).rmdir()


def coco_categories(registry: RobotRegistry) -> list[dict[str, Any]]:
    """One COCO category per robot type, with its keypoint names and 1-based skeleton."""
    return [
        {
            "id": robot.class_id + COCO_CATEGORY_OFFSET,
            "name": robot.name,
            "supercategory": "robot",
            "keypoints": robot.keypoint_names,
            "skeleton": (robot.skeleton_indices() + 1).tolist(),
            "fleetsight_class_id": robot.class_id,
        }
        for robot in registry.robot_types
    ]


def coco_annotation(robot: RobotTruth, annotation_id: int, image_id: int) -> dict[str, Any]:
    """COCO keypoint annotation: [x, y, v] * 22; v is 2 visible, 1 occluded in the image, 0 outside
    (x = y = 0)."""
    assert robot.bbox_xywh is not None
    flags = robot.visibility.astype(int)
    xy = np.where(flags[:, None] > 0, np.nan_to_num(robot.keypoints_px), 0.0)
    keypoints = np.column_stack([xy, flags]).ravel().tolist()
    x, y, w, h = (float(v) for v in robot.bbox_xywh)
    return {
        "id": annotation_id,
        "image_id": image_id,
        "category_id": robot.class_id + COCO_CATEGORY_OFFSET,
        "bbox": [x, y, w, h],
        "area": w * h,
        "iscrowd": 0,
        "keypoints": keypoints,
        "num_keypoints": int((flags > 0).sum()),
        "track_id": robot.robot_id,
    }


class CocoWriter:
    """Collects frames, then `to_dict()` gives a COCO keypoints dataset."""

    def __init__(self, registry: RobotRegistry, description: str = "FleetSight arena"):
        self.categories = coco_categories(registry)
        self.images: list[dict[str, Any]] = []
        self.annotations: list[dict[str, Any]] = []
        self.description = description

    def add(self, truth: FrameTruth, image_id: int, file_name: str) -> None:
        camera = truth.camera
        self.images.append(
            {
                "id": image_id,
                "file_name": file_name,
                "width": camera.width,
                "height": camera.height,
                "frame_index": truth.frame_index,
            }
        )
        for robot in truth.in_view():
            self.annotations.append(coco_annotation(robot, len(self.annotations) + 1, image_id))

    def to_dict(self) -> dict[str, Any]:
        return {
            "info": {"description": self.description},
            "images": self.images,
            "annotations": self.annotations,
            "categories": self.categories,
        }


def mot_visibility(robot: RobotTruth) -> float:
    """Share of the 22 keypoints that are visible: MOT's visibility column, by keypoints."""
    return float((robot.visibility == VISIBLE).mean())


def mot_lines(truth: FrameTruth, frame_number: int) -> list[str]:
    """MOTChallenge gt rows for robots in view: frame,id,x,y,w,h,conf=1,class=1,visibility."""
    rows = []
    for robot in truth.in_view():
        x, y, w, h = robot.bbox_xywh  # type: ignore[misc]
        rows.append(
            f"{frame_number},{robot.robot_id},{x:.2f},{y:.2f},{w:.2f},{h:.2f},1,1,{mot_visibility(robot):.3f}"
        )
    return rows


def seqinfo_text(name: str, fps: float, length: int, camera: Camera, image_ext: str) -> str:
    return (
        f"[Sequence]\nname={name}\nimDir=img1\nframeRate={fps:g}\nseqLength={length}\n"
        f"imWidth={camera.width}\nimHeight={camera.height}\nimExt={image_ext}\n"
    )


def pose_record(robot: RobotTruth) -> dict[str, Any]:
    """BOP-like object record: model-to-camera rotation (row-major 9) and translation (mm), plus
    the world pose."""
    T_cam, T_world = robot.T_camera_robot, robot.T_world_robot
    return {
        "obj_id": robot.class_id + COCO_CATEGORY_OFFSET,
        "class_id": robot.class_id,
        "class_name": robot.class_name,
        "robot_id": robot.robot_id,
        "in_view": robot.in_view,
        "cam_R_m2c": T_cam[:3, :3].ravel().tolist(),
        "cam_t_m2c": (T_cam[:3, 3] * 1000.0).tolist(),
        "world_R_m2w": T_world[:3, :3].ravel().tolist(),
        "world_t_m2w": (T_world[:3, 3] * 1000.0).tolist(),
        "T_world_robot": T_world.tolist(),
    }


def poses_document(camera: Camera, fps: float, frames: list[dict[str, Any]]) -> dict[str, Any]:
    T_cw = camera.T_camera_world
    return {
        "units": {"cam_t_m2c": "mm", "world_t_m2w": "mm", "T_world_robot": "m"},
        "camera": {
            **camera.to_dict(),
            "cam_K": camera.K.ravel().tolist(),
            "cam_R_w2c": T_cw[:3, :3].ravel().tolist(),
            "cam_t_w2c": (T_cw[:3, 3] * 1000.0).tolist(),
        },
        "fps": fps,
        "frames": frames,
    }


def _sequence_config(base: ArenaConfig | None, sequence: ExportSettings) -> ArenaConfig:
    data = (base or ArenaConfig()).model_dump()
    data["seed"], data["fps"] = sequence.seed, sequence.fps
    data["motion"]["robots"] = sequence.robots
    data["camera"]["height_m"] = sequence.height_m
    data["render"]["depth"]["enabled"] = sequence.write_depth or data["render"]["depth"]["enabled"]
    if data["robot_types"] is not None and len(data["robot_types"]) != sequence.robots:
        data["robot_types"] = None
    return ArenaConfig.model_validate(data)


def _write_image(path: Path, image: np.ndarray, image_format: str) -> None:
    params = (
        [cv2.IMWRITE_JPEG_QUALITY, 95]
        if image_format == "jpg"
        else [cv2.IMWRITE_PNG_COMPRESSION, 1]
    )
    if not cv2.imwrite(str(path), image, params):
        raise OSError(f"could not write {path}")


def export_sequence(
    out_dir: str | Path,
    sequence: ExportSettings | None = None,
    *,
    config: ArenaConfig | None = None,
    registry: RobotRegistry | None = None,
    progress: bool = False,
    overwrite: bool = False,
) -> dict[str, Any]:
    """Render a sequence and write images plus COCO, MOT and pose ground truth; returns a summary.

    `sequence` (default: ExportSettings()) sets the robots, camera height, fps and seed over the
    base `config`; its `purpose` enforces the seed split (training: seed < 10,000; evaluation:
    seed >= 10,000). `keyframe_every` = n keeps every n-th frame of the full-rate simulation (a
    low-frame-rate sequence at fps / n); written frames are numbered 1, 2, ... either way.
    `out_dir` must be new or empty; `overwrite`: a previous export's files there are removed first
    (prepare_export_folder).
    """
    sequence = sequence or ExportSettings()
    seed = sequence.seed
    (require_training_seed if sequence.purpose == "training" else require_evaluation_seed)(seed)
    prepare_export_folder(Path(out_dir), overwrite)
    arena = Arena(_sequence_config(config, sequence), registry)
    out = Path(out_dir)
    frame_indices = list(
        range(0, sequence.frames * sequence.keyframe_every, sequence.keyframe_every)
    )
    records = _render_frames(arena, out, frame_indices, sequence, progress)
    sequence_fps = sequence.fps / sequence.keyframe_every
    _write_ground_truth(arena, out, records, sequence_fps, len(frame_indices), sequence)
    return {
        "out_dir": str(out),
        "frames": len(frame_indices),
        "fps": sequence_fps,
        "annotations": len(records.coco.annotations),
        "mot_rows": len(records.mot_rows),
    }


@dataclass
class _Records:
    """What the frames of a sequence add up to, written once they are all rendered."""

    coco: CocoWriter
    mot_rows: list[str] = field(default_factory=list)
    pose_frames: list[dict[str, Any]] = field(default_factory=list)


def _render_frames(
    arena: Arena, out: Path, frame_indices: list[int], sequence: ExportSettings, progress: bool
) -> _Records:
    """Writes each frame's image (and depth) and collects its ground truth."""
    for folder in ("img1", "gt") + (("depth",) if sequence.write_depth else ()):
        (out / folder).mkdir(parents=True, exist_ok=True)
    records = _Records(CocoWriter(arena.registry, f"FleetSight arena seed {sequence.seed}"))
    numbered: Iterable[tuple[int, int]] = enumerate(frame_indices, start=1)
    if progress:
        from tqdm import tqdm

        numbered = tqdm(
            numbered, total=len(frame_indices), desc=f"rendering {out.name}", unit="frame"
        )
    image_format = sequence.image_format
    for number, frame_index in numbered:
        image, depth, truth = arena.render(frame_index)
        name = f"img1/{number:06d}.{image_format}"
        _write_image(out / name, image, image_format)
        if sequence.write_depth and depth is not None:
            cv2.imwrite(
                str(out / f"depth/{number:06d}.png"),
                np.round(depth * 1000.0).clip(0, 65535).astype(np.uint16),
            )
        records.coco.add(truth, number, name)
        records.mot_rows += mot_lines(truth, number)
        records.pose_frames.append(
            {
                "frame": number,
                "frame_index": frame_index,
                "time_s": truth.time_s,
                "image": name,
                "objects": [pose_record(r) for r in truth.robots],
            }
        )
    return records


def _write_ground_truth(
    arena: Arena,
    out: Path,
    records: _Records,
    sequence_fps: float,
    length: int,
    sequence: ExportSettings,
) -> None:
    mot_rows = records.mot_rows
    (out / "gt" / "gt.txt").write_text(
        "\n".join(mot_rows) + ("\n" if mot_rows else ""), encoding="utf-8"
    )
    types = zip(arena.robot_ids, arena.class_ids, arena.robot_type_names, strict=True)
    (out / "gt" / "robot_types.json").write_text(
        json.dumps(
            {str(i): {"class_id": int(c), "class_name": n} for i, c, n in types},
            indent=1,
        ),
        encoding="utf-8",
    )
    image_ext = f".{sequence.image_format}"
    (out / "seqinfo.ini").write_text(
        seqinfo_text(out.name, sequence_fps, length, arena.camera, image_ext), encoding="utf-8"
    )
    (out / "annotations_coco.json").write_text(json.dumps(records.coco.to_dict()), encoding="utf-8")
    (out / "poses.json").write_text(
        json.dumps(poses_document(arena.camera, sequence_fps, records.pose_frames)),
        encoding="utf-8",
    )
    (out / "camera.json").write_text(json.dumps(arena.camera.to_dict(), indent=1), encoding="utf-8")
    (out / "sequence.json").write_text(
        json.dumps(
            {
                "purpose": sequence.purpose,
                "seed": sequence.seed,
                "keyframe_every": sequence.keyframe_every,
                "config": arena.config.model_dump(),
            },
            indent=1,
        ),
        encoding="utf-8",
    )
