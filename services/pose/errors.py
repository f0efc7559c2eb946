"""Errors of the pose stage.

`NoPose` is how a step of PnP-FT says "this detection gets no pose": it carries a short reason
word (counted per reason) and a sentence for people. It never leaves `PnPFT.estimate`, which turns
it into a wire `PoseFailure`.
"""

from __future__ import annotations

from fleetsight.common.errors import FleetSightError


class PoseError(FleetSightError):
    """Base of the pose stage's errors."""


class SolverFailed(PoseError):
    """A PnP solver found no usable solution (degenerate points, OpenCV refused, behind the
    camera)."""


class CalibrationError(PoseError):
    """A calibration file is missing, unreadable, or a calibration run failed its quality check."""


class NoPose(PoseError):
    """No pose for one detection; `reason` is the counter key, `detail` the explanation."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason
        self.detail = detail
