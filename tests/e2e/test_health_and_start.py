"""`fleetsight up` as real processes: /v1/health against the config (a service given up on a
configuration error, one never started), and a short recording that waits for the pipeline."""

import textwrap
import time

import cv2
import pytest
from support import alive

from fleetsight.camera.sources.settings import SyntheticSourceSettings
from fleetsight.camera.sources.synthetic import SyntheticSource
from fleetsight.common.calibration import CameraCalibration
from fleetsight.common.errors import TransportError
from fleetsight.common.settings import ZenohSettings
from fleetsight.common.simple_robot import SimpleRobotModel
from fleetsight.common.zenoh_session import open_session
from fleetsight.proto.messages import TrackSet

pytestmark = pytest.mark.timeout(150)
WEIGHTS_ERROR = (
    "detector: cannot run as configured (exit code 2), not restarted: "
    "detector weights /nonexistent.pt: file not found"
)
NEVER_STARTED = (
    "pose: never started (needed: the tracker's input is poses; supervisor.services does not "
    "list it)"
)


def test_health_names_a_service_given_up_and_one_never_started(system_factory):
    system = system_factory(
        detector={"model": {"type": "network", "weights": "/nonexistent.pt"}},
        supervisor={"services": ["camera", "detector", "tracker", "gateway"]},
    )
    health = system.wait_for(
        lambda: (h := system.get("/v1/health"))["status"] == "down" and h,
        90,
        "health to say the detector is down",
    )
    assert health["supervised"] is True
    assert health["reasons"] == [WEIGHTS_ERROR, NEVER_STARTED], health["reasons"]
    rows = {row["service"]: row for row in health["services"]}
    assert rows["detector"]["state"] == "given_up" and rows["pose"]["state"] == "missing"
    assert rows["detector"]["supervisor"]["exit_code"] == 2
    assert {rows[s]["state"] for s in ("router", "camera", "tracker", "gateway")} == {"running"}
    # Reported at once and never retried: past several restart backoffs, still one start.
    time.sleep(2.0)
    log = system.log()
    assert log.count("started detector") == 1, log
    assert "detector cannot run as configured (exit code 2): detector weights" in log
    assert "detector exited" not in log
    assert system.get("/v1/health")["reasons"] == [WEIGHTS_ERROR, NEVER_STARTED]


# The detector's process sleeps before it starts, as a real model's loading does (the keypoint
# network's takes seconds on a loaded machine), while the colour-blob detector keeps the test's
# frames exact. Only the detector's process: the others check their own command line.
SLOW_DETECTOR = textwrap.dedent(
    """
    import sys, time
    if sys.argv[1:3] == ["run", "detector"]:
        time.sleep(8)
    """
)


@pytest.fixture
def recording(tmp_path):
    """20 frames of the synthetic box robots as PNG files, rendered for 5 fps playback."""
    folder = tmp_path / "run1"
    folder.mkdir()
    settings = SyntheticSourceSettings(fps=5, frames=20)
    source = SyntheticSource(settings, CameraCalibration(), SimpleRobotModel())
    for index in range(20):
        cv2.imwrite(str(folder / f"{index:04d}.png"), source.read().image)
    return folder


def subscribe_tracks(endpoint: str, received: list[TrackSet], deadline_s: float = 30):
    deadline = time.monotonic() + deadline_s
    while True:
        try:
            session = open_session(ZenohSettings(connect=[endpoint]))
            break
        except TransportError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)
    session.declare_subscriber(
        "fleetsight/cam0/tracks",
        lambda sample: received.append(TrackSet.model_validate_json(sample.payload.to_bytes())),
    )
    return session


def test_a_short_recording_waits_for_the_pipeline(system_factory, recording, tmp_path):
    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(SLOW_DETECTOR)
    system = system_factory(
        extra_env={"PYTHONPATH": str(site)},
        # Recorded through the default calibration, which the camera entry names (a real camera
        # must name one).
        cameras=[
            {
                "id": "cam0",
                "source": {"type": "images", "path": str(recording), "fps": 5},
                "calibration": {"camera_id": "cam0"},
            }
        ],
    )
    received: list[TrackSet] = []
    session = subscribe_tracks(system.router_endpoint, received)
    try:
        system.wait_for(lambda: "source ended" in _camera_detail(system), 90, "the camera to end")
        system.wait_for(lambda: len(received) >= 16, 10, "tracks of most frames")
        time.sleep(1.0)  # the last frames' tracks
    finally:
        session.close()
    log = system.log()
    assert (
        "camera cam0: waiting up to 60 s for detector, pose, tracker to be alive before the "
        "first frame" in log
    )
    assert "camera cam0: detector, pose, tracker alive; starting" in log
    seqs = [tracks.seq for tracks in received]
    assert len(received) >= 16 and len(set(seqs)) == len(seqs), seqs
    assert seqs[0] <= 2, f"the first frames were lost: {seqs}"
    confirmed = [t for t in received[-1].tracks if t.state == "confirmed"]
    assert len(confirmed) == 5, received[-1]
    detector = next(r for r in system.get("/v1/health")["services"] if r["service"] == "detector")
    assert detector["status"]["processed"] >= 16
    assert alive(system.process.pid)


def _camera_detail(system) -> str:
    for row in system.get("/v1/health")["services"]:
        if row["service"] == "camera" and row["status"]:
            return row["status"]["detail"]
    return ""
