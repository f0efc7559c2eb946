"""The `fleetsight` command as a user runs it (a fresh process): --version, `config check`, and
configuration mistakes that must read as one reason and exit 2, never a traceback."""

import subprocess
import sys
from importlib.metadata import version

import pytest
import yaml
from support import REPO, clean_environment

pytestmark = pytest.mark.timeout(120)


def fleetsight(*arguments, env=None, cwd=REPO):
    return subprocess.run(
        [sys.executable, "-m", "fleetsight.cli", *arguments],
        capture_output=True,
        text=True,
        timeout=60,
        env=dict(clean_environment(), **(env or {})),
        cwd=cwd,
    )


def refused(result) -> list[str]:
    """The error lines of a run that must have been refused as a configuration mistake."""
    assert result.returncode == 2, (result.returncode, result.stdout, result.stderr)
    assert "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert lines and lines[0].startswith("fleetsight: error: "), result.stderr
    return lines


def test_version():
    result = fleetsight("--version")
    assert result.returncode == 0
    assert result.stdout == f"fleetsight {version('fleetsight')}\n"


def test_a_connect_variable_that_is_not_json():
    result = fleetsight("run", "detector", env={"FLEETSIGHT_ZENOH__CONNECT": "tcp/10.0.0.2:7447"})
    assert refused(result) == [
        "fleetsight: error: environment variable FLEETSIGHT_ZENOH__CONNECT (zenoh.connect) takes "
        """JSON (a list, e.g. FLEETSIGHT_ZENOH__CONNECT='["tcp/127.0.0.1:7447"]'); got """
        "'tcp/10.0.0.2:7447'"
    ]


def test_an_unknown_source_type_lists_the_types(tmp_path):
    config = tmp_path / "lab.yaml"
    config.write_text("cameras:\n  - id: cam0\n    source: {type: webcam}\n")
    lines = refused(fleetsight("run", "camera", "--config", str(config)))
    assert lines[1:] == [
        "  cameras.0.source.type: unknown type 'webcam'; the types are synthetic, sim, video, "
        "images, device, realsense"
    ]
    assert "tag_of" not in "\n".join(lines)


def test_config_check_summarises_a_valid_config(tmp_path):
    images = tmp_path / "run1"
    images.mkdir()
    config = tmp_path / "lab.yaml"
    config.write_text(
        yaml.safe_dump(
            {
                "cameras": [
                    {
                        "id": "cam0",
                        "source": {"type": "images", "path": str(images), "fps": 5},
                        "calibration": {"camera_id": "cam0"},
                    },
                    {
                        "id": "cam1",
                        "source": {"type": "device", "device": 2},
                        "calibration": {"camera_id": "cam1"},
                    },
                ],
                "pose": {"solver": {"type": "planar"}},
                "gateway": {"port": 9100},
            }
        )
    )
    result = fleetsight("config", "check", str(config), env={"FLEETSIGHT_GATEWAY__HOST": "0.0.0.0"})
    assert result.returncode == 0, result.stderr
    summary = result.stdout.strip()
    assert "\n" not in summary  # one paragraph
    for part in (
        f"config file {config} with FLEETSIGHT_ overrides GATEWAY__HOST is valid.",
        f"2 cameras: cam0 (images {images} at 5 fps); cam1 (device 2 at 30 fps).",
        "Detector: network, torch backend, the shipped weights on cpu, refiner on.",
        "Pose solver: planar.",
        "Tracker: deepsort on poses.",
        "Gateway: http://0.0.0.0:9100.",
        "`fleetsight up` runs a Zenoh router on tcp/127.0.0.1:7447, then camera, detector, pose, "
        "tracker, gateway",
    ):
        assert part in summary


def test_config_check_notes_a_stage_up_will_not_start(tmp_path):
    config = tmp_path / "lab.yaml"
    config.write_text("supervisor:\n  services: [camera, detector, tracker, gateway]\n")
    result = fleetsight("config", "check", str(config))
    assert result.returncode == 0
    assert (
        "Note: pose is not in supervisor.services but is needed (the tracker's input is poses)"
        in result.stdout
    )


def test_config_check_reports_every_missing_file(tmp_path):
    config = tmp_path / "lab.yaml"
    config.write_text(
        yaml.safe_dump(
            {
                "cameras": [
                    {"id": "cam0", "source": {"type": "images", "path": "/nowhere/run1"}},
                    {"id": "cam1", "source": {"type": "video", "path": "clip.mp4"}},
                ],
                "detector": {"model": {"weights": "/nonexistent.pt"}},
                "pose": {"calibration_dir": str(tmp_path / "calibrations")},
                "tracker": {"state_file": "/no/folder/tracks.json"},
            }
        )
    )
    lines = refused(fleetsight("config", "check", str(config), cwd=tmp_path))
    assert lines == [
        f"fleetsight: error: config file {config} names files that do not exist:",
        "  cameras.0.source.path: no such folder /nowhere/run1",
        f"  cameras.1.source.path: no such file clip.mp4 (relative to {tmp_path})",
        "  detector.model.weights: no such file /nonexistent.pt",
        f"  pose.calibration_dir: no such folder {tmp_path / 'calibrations'}",
        "  tracker.state_file: no folder /no/folder to write tracks.json in",
    ]


def test_config_check_names_the_export_an_onnx_backend_needs(tmp_path):
    config = tmp_path / "lab.yaml"
    weights = tmp_path / "model.onnx"
    weights.write_bytes(b"not really onnx: check looks for files, the detector reads them")
    config.write_text(f"detector:\n  model: {{backend: onnx, weights: {weights}}}\n")
    lines = refused(fleetsight("config", "check", str(config)))
    assert lines[1:] == [
        f"  detector.model.refiner_weights: not set, so the detector reads "
        f"{tmp_path / 'keypoint_refiner.onnx'}, which does not exist; "
        "`fleetsight export detector --onnx` writes it"
    ]


def test_config_check_refuses_an_invalid_config_with_its_reason(tmp_path):
    config = tmp_path / "lab.yaml"
    config.write_text("gateway:\n  prot: 9000\n")
    assert refused(fleetsight("config", "check", str(config)))[1:] == [
        "  gateway.prot: unknown key"
    ]
    assert refused(fleetsight("config", "check", str(tmp_path / "none.yaml")))[0].startswith(
        "fleetsight: error: cannot read config file"
    )
