"""A sim camera's calibration, computed from its settings without the simulator, is the arena's."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from fleetsight.arena.scene import camera_from_config
from fleetsight.arena.settings import CAMERA_PRESETS, CameraConfig
from fleetsight.camera.calibration import effective_calibration
from fleetsight.camera.settings import CameraSettings
from fleetsight.camera.sources.settings import SimSourceSettings, SyntheticSourceSettings
from fleetsight.common.calibration import CameraCalibration
from fleetsight.common.pinhole import camera_matrix, world_from_camera

PLACEMENTS = [
    {},
    {"height_m": 2.5, "tilt_deg": 30.0, "yaw_deg": -40.0, "x_m": 0.3, "y_m": -0.2},
    {"height_m": 0.8, "tilt_deg": 12.0, "distortion": False},
]


def _sim_camera(camera: dict[str, object]) -> CameraSettings:
    return CameraSettings(id="simcam", source=SimSourceSettings(arena={"camera": camera}))


@pytest.mark.parametrize("preset", sorted(CAMERA_PRESETS))
@pytest.mark.parametrize("placement", PLACEMENTS)
def test_a_sim_cameras_calibration_is_the_arenas_camera(preset, placement):
    settings = _sim_camera({"preset": preset, **placement})
    calibration = effective_calibration(settings)
    arena_camera = camera_from_config(settings.source.arena.camera)
    assert (calibration.width, calibration.height) == (arena_camera.width, arena_camera.height)
    np.testing.assert_array_equal(camera_matrix(calibration), arena_camera.K)
    np.testing.assert_array_equal(calibration.distortion, arena_camera.dist)
    np.testing.assert_allclose(
        world_from_camera(calibration), arena_camera.T_world_camera, atol=1e-12
    )


def test_the_preset_numbers_reach_the_calibration():
    settings = _sim_camera({"preset": "d435i_1920x1080", "height_m": 2.2})
    calibration = effective_calibration(settings)
    assert (calibration.width, calibration.height, calibration.fx, calibration.cy) == (
        1920,
        1080,
        1380.0,
        540.0,
    )
    assert calibration.position_m == pytest.approx([0.0, 0.0, 2.2])
    assert calibration.camera_id is None  # the configuration names the camera, not its calibration


def test_a_calibration_dict_in_the_arena_settings_wins():
    fixed = camera_from_config(CameraConfig(height_m=1.1, tilt_deg=20.0)).to_dict()
    settings = _sim_camera({"height_m": 3.0, "calibration": fixed})
    np.testing.assert_allclose(
        world_from_camera(effective_calibration(settings)), fixed["T_world_camera"], atol=1e-12
    )


def test_other_sources_use_the_configured_calibration():
    configured = CameraCalibration(fx=700.0, position_m=[0.5, 0.0, 1.8])
    settings = CameraSettings(source=SyntheticSourceSettings(), calibration=configured)
    assert effective_calibration(settings) == configured


def test_the_sim_calibration_loads_no_simulator():
    """What the pose process does (runner.py): settings in, calibrations out; of the arena only its
    settings, and neither OpenCV nor SciPy."""
    code = (
        "import sys, json\n"
        "from fleetsight.camera.calibration import effective_calibration\n"
        "from fleetsight.camera.settings import CameraSettings\n"
        "effective_calibration(CameraSettings())\n"
        "heavy = ('fleetsight.arena', 'cv2', 'scipy')\n"
        "print(json.dumps(sorted(m for m in sys.modules if m.startswith(heavy))))\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    )
    assert json.loads(result.stdout) == ["fleetsight.arena", "fleetsight.arena.settings"]
