"""Read a COCO keypoints label file (as CVAT and Label Studio export it) against the robot registry.

Categories are matched to robot types by name; each category's `keypoints` list must name the
registry's keypoints of that type (any order: they are reordered to the registry's). Images are
read from `images_dir` by `file_name`. Anything that does not fit is refused with a ConfigError
naming the file and the problem.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from fleetsight.common.errors import ConfigError
from fleetsight.robots.registry import RobotRegistry

from ..evaluation.sequences import TruthRobot


@dataclass(frozen=True)
class LabelledImage:
    path: Path
    robots: tuple[TruthRobot, ...]

    def read_bgr(self) -> np.ndarray:
        image = cv2.imread(str(self.path), cv2.IMREAD_COLOR)
        if image is None:
            raise ConfigError(f"labelled image {self.path}: missing or not a readable image")
        return image


def load_coco_keypoints(
    labels_path: str | Path, images_dir: str | Path, registry: RobotRegistry
) -> list[LabelledImage]:
    """Every image of the label file with its robots in registry keypoint order."""
    labels_path, images_dir = Path(labels_path), Path(images_dir)
    document = _read_json(labels_path)
    orders = _category_orders(labels_path, document, registry)
    robots_by_image: dict[int, list[TruthRobot]] = {}
    for annotation in _entries(labels_path, document, "annotations"):
        robot = _robot(labels_path, annotation, orders)
        if robot is not None:
            robots_by_image.setdefault(int(annotation["image_id"]), []).append(robot)
    return [
        LabelledImage(
            images_dir / str(image["file_name"]), tuple(robots_by_image.get(int(image["id"]), ()))
        )
        for image in _entries(labels_path, document, "images")
    ]


def _read_json(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise ConfigError(f"labels {path}: file not found")
    try:
        document = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise ConfigError(f"labels {path}: not a JSON document: {error}") from error
    if not isinstance(document, dict):
        raise ConfigError(
            f"labels {path}: expected a COCO object with images, annotations, categories"
        )
    return document


def _entries(path: Path, document: dict[str, Any], key: str) -> Iterator[dict[str, Any]]:
    entries = document.get(key)
    if not isinstance(entries, list):
        raise ConfigError(f"labels {path}: no {key!r} list")
    yield from entries


def _category_orders(
    path: Path, document: dict[str, Any], registry: RobotRegistry
) -> dict[int, tuple[int, np.ndarray]]:
    """category id -> (class id, per registry keypoint its index in the category's keypoints)."""
    orders = {}
    for category in _entries(path, document, "categories"):
        name = str(category.get("name"))
        try:
            robot = registry.by_name(name)
        except KeyError:
            raise ConfigError(
                f"labels {path}: category {name!r} is not a robot type of the registry "
                f"({registry.class_names})"
            ) from None
        names = list(category.get("keypoints") or [])
        missing = [k for k in robot.keypoint_names if k not in names]
        if missing:
            raise ConfigError(
                f"labels {path}: category {name!r} lacks keypoints {missing[:3]}"
                f"{' ...' if len(missing) > 3 else ''}"
            )
        orders[int(category["id"])] = (
            robot.class_id,
            np.array([names.index(k) for k in robot.keypoint_names]),
        )
    return orders


def _robot(
    path: Path, annotation: dict[str, Any], orders: dict[int, tuple[int, np.ndarray]]
) -> TruthRobot | None:
    category = int(annotation.get("category_id", -1))
    if category not in orders:
        raise ConfigError(
            f"labels {path}: annotation {annotation.get('id')} has unknown category {category}"
        )
    class_id, order = orders[category]
    try:
        keypoints = np.asarray(annotation["keypoints"], dtype=np.float64).reshape(-1, 3)[order]
        bbox = np.asarray(annotation["bbox"], dtype=np.float64).reshape(4)
    except (KeyError, ValueError, IndexError) as error:
        raise ConfigError(
            f"labels {path}: annotation {annotation.get('id')}: bad keypoints or bbox: {error}"
        ) from error
    if annotation.get("iscrowd"):
        return None
    return TruthRobot(class_id, bbox, keypoints[:, :2], keypoints[:, 2].astype(np.int64))
