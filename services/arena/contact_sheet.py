"""Contact sheet: arena frames at camera heights 0.5, 1.5 and 2.5 m with ground truth drawn on.

    python -m fleetsight.arena.contact_sheet [out.png]     (default docs/arena/contact_sheet.png)
    python -m fleetsight.arena.contact_sheet --crowded [out.png]   (docs/arena/crowded.png)

The crowded frame is one frame of the tracking benchmark's crowded scenario (20 robots, 2.5 m up,
CROWDED_MOTION) with its truth drawn.

Top row: camera looking straight down; bottom row: tilted 30 degrees. Keypoints: green dot =
visible, red ring = occluded (in the image); skeleton in thin yellow; 2D box in blue.
"""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np

from fleetsight.arena.scene import Arena
from fleetsight.arena.settings import CROWDED_MOTION, ArenaConfig
from fleetsight.arena.truth import OCCLUDED, VISIBLE, FrameTruth

HEIGHTS_M = (0.5, 1.5, 2.5)
TILTS_DEG = (0.0, 30.0)
DEFAULT_OUT = Path(__file__).resolve().parents[2] / "docs" / "arena" / "contact_sheet.png"
CROWDED_OUT = DEFAULT_OUT.with_name("crowded.png")
CROWDED_HEIGHT_M = 2.5


def draw_truth(image: np.ndarray, truth: FrameTruth, arena: Arena) -> np.ndarray:
    """A copy of `image` with keypoints, skeletons, boxes and ids drawn."""
    canvas = image.copy()
    for robot in truth.in_view():
        edges = arena.registry.by_class_id(robot.class_id).skeleton_indices()
        points = robot.keypoints_px
        for a, b in edges:
            if robot.visibility[a] > 0 and robot.visibility[b] > 0:
                cv2.line(
                    canvas,
                    tuple(np.round(points[a]).astype(int)),
                    tuple(np.round(points[b]).astype(int)),
                    (0, 215, 255),
                    1,
                    cv2.LINE_AA,
                )
        for point, flag in zip(points, robot.visibility, strict=True):
            centre = tuple(np.round(point).astype(int))
            if flag == VISIBLE:
                cv2.circle(canvas, centre, 3, (40, 220, 40), -1, cv2.LINE_AA)
            elif flag == OCCLUDED:
                cv2.circle(canvas, centre, 4, (40, 40, 230), 1, cv2.LINE_AA)
        x, y, w, h = np.round(robot.bbox_xywh).astype(int)  # type: ignore[arg-type]
        cv2.rectangle(canvas, (x, y), (x + w, y + h), (230, 120, 30), 1)
        cv2.putText(
            canvas,
            f"{robot.robot_id}:{robot.class_name}",
            (x + 2, max(y - 4, 12)),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.4,
            (255, 255, 255),
            1,
            cv2.LINE_AA,
        )
    return canvas


def render_tile(height_m: float, tilt_deg: float, seed: int, frame_index: int) -> np.ndarray:
    robots = 3 if height_m < 1.0 else 5
    config = ArenaConfig.model_validate(
        {
            "seed": seed,
            "camera": {"height_m": height_m, "tilt_deg": tilt_deg},
            "motion": {"robots": robots, "mode": "random", "outside_margin_m": 0.0},
        }
    )
    arena = Arena(config)
    image, _, truth = arena.render(frame_index)
    tile = draw_truth(image, truth, arena)
    cv2.putText(
        tile,
        f"h={height_m} m tilt={tilt_deg:g} deg seed={seed}",
        (8, 20),
        cv2.FONT_HERSHEY_SIMPLEX,
        0.55,
        (255, 255, 255),
        2,
        cv2.LINE_AA,
    )
    return tile


def contact_sheet(seed: int = 3, frame_index: int = 45) -> np.ndarray:
    rows = [
        np.hstack([render_tile(h, tilt, seed + k, frame_index) for k, h in enumerate(HEIGHTS_M)])
        for tilt in TILTS_DEG
    ]
    return np.vstack(rows)


def crowded_frame(seed: int = 3, frame_index: int = 150) -> np.ndarray:
    """One frame of the crowded tracking scenario (`eval tracking --arena --scenario crowded`)
    with its truth drawn; the robots outside the view are counted in the caption."""
    config = ArenaConfig.model_validate(
        {"seed": seed, "camera": {"height_m": CROWDED_HEIGHT_M}, "motion": CROWDED_MOTION}
    )
    arena = Arena(config)
    image, _, truth = arena.render(frame_index)
    tile = draw_truth(image, truth, arena)
    caption = (
        f"crowded: {len(truth.in_view())} of {config.motion.robots} robots in view, "
        f"camera {CROWDED_HEIGHT_M} m up, seed {seed}, frame {frame_index}"
    )
    bar = np.zeros((26, tile.shape[1], 3), dtype=tile.dtype)  # below the image: covers no robot
    cv2.putText(
        bar, caption, (8, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA
    )
    return np.vstack([tile, bar])


def main(argv: list[str] | None = None) -> Path:
    args = list(sys.argv[1:] if argv is None else argv)
    crowded = "--crowded" in args
    args = [a for a in args if a != "--crowded"]
    out = Path(args[0]) if args else (CROWDED_OUT if crowded else DEFAULT_OUT)
    out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(out), crowded_frame() if crowded else contact_sheet())
    print(out)
    return out


if __name__ == "__main__":
    main()
