"""The calibration a camera's frames are solved with, as the pose and tracker processes get it.

A real camera's comes from its configuration (or a calibration file the pose service watches); a
sim camera's is computed from its arena camera settings with the same numbers the arena renders
with (fleetsight.common.pinhole), so the pose process needs no simulator to know it.
"""

from __future__ import annotations

from fleetsight.common.calibration import CameraCalibration
from fleetsight.common.pinhole import Pinhole, calibration_of

from .settings import CameraSettings
from .sources.settings import SimSourceSettings, SyntheticSourceSettings


def effective_calibration(camera: CameraSettings) -> CameraCalibration | None:
    """What the pose service solves with: the simulator's own for `sim`, else `calibration`
    (for `synthetic`, the default camera it renders through when none is given). None: a real
    camera whose calibration the pose service reads from its calibration_dir."""
    if isinstance(camera.source, SimSourceSettings):
        return calibration_of(Pinhole.placed(camera.source.arena.camera))
    if camera.calibration is None and isinstance(camera.source, SyntheticSourceSettings):
        return CameraCalibration()
    return camera.calibration
