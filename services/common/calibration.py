"""A camera's calibration as configured: pinhole intrinsics, distortion, pose in the world.

The camera service renders or captures with it and the pose service solves with it; neither
learns anything from the other at run time. World frame: Z up, floor z = 0, metres. Camera frame:
OpenCV's (x right, y down, z forward).

A leaf (pydantic only: it sits inside the camera settings). Its matrices, projection and file are
functions: fleetsight.common.pinhole, .projection and .calibration_file.
"""

from __future__ import annotations

from pydantic import Field, field_validator

from .settings import StrictModel

LOOKING_STRAIGHT_DOWN = [1.0, 0.0, 0.0, 0.0]
"""Camera rotation in the world for a camera looking down: camera x = world x, y = -y, z = -z."""


class CameraCalibration(StrictModel):
    """Defaults: a RealSense D435i-like colour stream at 640x480, 2 m above the floor.

    Files: fleetsight.common.calibration_file (read_calibration, write_calibration, ...).
    """

    camera_id: str | None = Field(
        None, description="camera this calibration belongs to (files carry it)"
    )
    rms_px: float | None = Field(
        None, ge=0, description="reprojection RMS of the intrinsic calibration"
    )
    source: str | None = Field(
        None, description="how it was made, e.g. 'chessboard 9x6, 23 images'"
    )
    created: str | None = Field(None, description="ISO 8601 time of the calibration")

    width: int = Field(640, gt=0)
    height: int = Field(480, gt=0)
    fx: float = Field(615.0, gt=0)
    fy: float = Field(615.0, gt=0)
    cx: float = 320.0
    cy: float = 240.0
    distortion: list[float] = Field(
        default_factory=lambda: [0.0] * 5, description="OpenCV order k1, k2, p1, p2, k3"
    )
    position_m: list[float] = Field(
        default_factory=lambda: [0.0, 0.0, 2.0],
        min_length=3,
        max_length=3,
        description="camera centre in the world frame",
    )
    rotation_xyzw: list[float] = Field(
        default_factory=lambda: list(LOOKING_STRAIGHT_DOWN),
        min_length=4,
        max_length=4,
        description="camera orientation in the world frame",
    )

    @field_validator("distortion")
    @classmethod
    def _five_coefficients(cls, values: list[float]) -> list[float]:
        if len(values) != 5:
            raise ValueError("distortion needs 5 coefficients: k1, k2, p1, p2, k3")
        return values
