"""The robot model of the foundation's simple pipeline: a box with a front marker.

The simple stages (synthetic camera, colour-blob detector, planar pose) agree on this shape and on
its five keypoints (fleetsight.common.geometry.simple_robot_keypoints). The robot registry of
the full arena replaces it. A leaf: it sits in the system settings.
"""

from __future__ import annotations

from pydantic import Field

from .settings import StrictModel

SIMPLE_KEYPOINT_NAMES = (
    "front_marker",
    "top_front_left",
    "top_front_right",
    "top_rear_right",
    "top_rear_left",
)


class SimpleRobotModel(StrictModel):
    """Dimensions in metres; robot frame x forward, y left, z up, origin on the floor."""

    class_id: int = Field(0, ge=0)
    class_name: str = "robot"
    length_m: float = Field(0.32, gt=0)
    width_m: float = Field(0.24, gt=0)
    height_m: float = Field(0.12, gt=0, description="height of the top plate above the floor")
    marker_offset_m: float = Field(0.10, description="front marker centre ahead of the middle")
    marker_radius_m: float = Field(0.03, gt=0)
