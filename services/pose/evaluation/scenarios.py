"""Arena sequences for pose evaluation and the loop that scores a keypoint source on them.

The seed's section 4.1.2: one robot driving a circle under a camera at 0.5, 1.5 and 2.5 m; we add
a 5-robot formation (leader on a circle, followers in a double column) at each height.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from fleetsight.arena.scene import Arena
from fleetsight.common.calibration import CameraCalibration
from fleetsight.common.calibration_file import calibration_from_dict
from fleetsight.pose.pnp_ft import PnPFT
from fleetsight.proto.messages import Pose

from .metrics import pose_errors
from .sources import KeypointSource, SourcedDetection

HEIGHTS_M = (0.5, 1.5, 2.5)


@dataclass(frozen=True)
class Scenario:
    name: str
    height_m: float
    robots: int

    def arena_config(self, seed: int, depth: bool) -> dict[str, Any]:
        return {
            "seed": seed,
            "camera": {"height_m": self.height_m},
            "motion": {
                "mode": "formation",
                "robots": self.robots,
                "formation": {"leader_path": "circle"},
            },
            "render": {"depth": {"enabled": depth}},
        }


def scenarios(heights: tuple[float, ...] = HEIGHTS_M) -> list[Scenario]:
    return [
        Scenario(name, height, robots)
        for height in heights
        for name, robots in (("circle", 1), ("formation", 5))
    ]


@dataclass(frozen=True)
class PoseRecord:
    """One robot in one frame: its (6,) errors (None when it got no pose), the failure reason, and
    whether its pose was flagged `unreliable`."""

    scenario: str
    height_m: float
    seed: int
    frame_index: int
    time_s: float
    robot_id: int
    errors: np.ndarray | None
    reason: str | None
    unreliable: bool = False


def run_sequence(
    scenario: Scenario,
    seed: int,
    source: KeypointSource,
    estimator: PnPFT,
    frames: int,
    stride: int = 1,
    *,
    use_depth: bool = False,
) -> Iterator[PoseRecord]:
    """Score `estimator` on the keypoints `source` gives for frames 0, stride, ... < frames."""
    arena = Arena.from_config(scenario.arena_config(seed, use_depth))
    # The sim writes its own calibration.
    calibration = calibration_from_dict(arena.camera.to_dict())
    render = use_depth or source.needs_image
    for frame_index in range(0, frames, stride):
        image, depth, truth = (
            arena.render(frame_index) if render else (None, None, arena.truth(frame_index))
        )
        sourced = source.detections(image, truth)
        for record in _frame_records(estimator, sourced, calibration, depth):
            errors, reason, unreliable, robot = record
            yield PoseRecord(
                scenario=scenario.name,
                height_m=scenario.height_m,
                seed=seed,
                frame_index=frame_index,
                time_s=truth.time_s,
                robot_id=robot.truth.robot_id,
                errors=errors,
                reason=reason,
                unreliable=unreliable,
            )


def _frame_records(
    estimator: PnPFT,
    sourced: list[SourcedDetection],
    calibration: CameraCalibration,
    depth: np.ndarray | None,
) -> list[tuple[np.ndarray | None, str | None, bool, SourcedDetection]]:
    """Per robot of one frame: (6,) errors of its pose, or why it has none ("not_detected": no
    detection), whether the pose is flagged unreliable, and the robot. The frame's detections
    are solved together (`PnPFT.estimate_frame`, as the pose service does)."""
    detected = [s for s in sourced if s.detection is not None]
    results = iter(
        estimator.estimate_frame(
            [s.detection for s in detected if s.detection is not None],
            calibration,
            depth_image=depth,
        )
    )
    records: list[tuple[np.ndarray | None, str | None, bool, SourcedDetection]] = []
    for robot in sourced:
        if robot.detection is None:
            records.append((None, "not_detected", False, robot))
            continue
        result = next(results)
        if isinstance(result, Pose):
            errors = pose_errors(result, robot.truth.T_world_robot)
            records.append((errors, None, "unreliable" in result.flags, robot))
        else:
            records.append((None, result.reason, False, robot))
    return records


SourceFactory = Callable[[int], KeypointSource]
