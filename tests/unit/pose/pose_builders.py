"""Builders shared by the pose unit tests (a module, not conftest.py, so tests import it by a
name no other test folder uses)."""

from __future__ import annotations

import numpy as np

from fleetsight.proto.messages import Detection


def detection_for(
    camera, robot, world_from_robot, noise_px=0.0, seed=0, confidence=0.9
) -> Detection:
    """`robot` at (4, 4) world_from_robot as an arena `camera` sees it: its keypoints' exact
    projections plus N(0, noise_px) noise, each at `confidence`, boxed by their extent."""
    pixels, _ = camera.project(
        robot.keypoints_xyz() @ world_from_robot[:3, :3].T + world_from_robot[:3, 3]
    )
    pixels = pixels + np.random.default_rng(seed).normal(0.0, noise_px, pixels.shape)
    low, high = pixels.min(axis=0), pixels.max(axis=0)
    rows = np.column_stack([pixels, np.full(len(pixels), confidence)])
    return Detection(
        class_id=robot.class_id,
        class_name=robot.name,
        score=0.9,
        box_xyxy=[*low.tolist(), *high.tolist()],
        keypoints=rows.tolist(),
    )


def with_keypoints(detection: Detection, rows: np.ndarray) -> Detection:
    """The detection with its (K, 3) keypoint rows replaced."""
    return detection.model_copy(update={"keypoints": np.asarray(rows).tolist()})
