"""A file source's first frame waits for the pipeline (liveliness on real Zenoh sessions over
loopback, in this process), for at most its timeout; live sources never wait."""

import logging
import threading
import time

import numpy as np
import pytest
from support import loopback_zenoh

from fleetsight.camera.service import CameraService, StartCondition
from fleetsight.camera.settings import CameraSettings
from fleetsight.camera.sources.base import CapturedFrame, FrameSource
from fleetsight.common.runtime import ServiceRuntime
from fleetsight.runner import _file_source_start
from fleetsight.settings import FleetSightSettings

pytestmark = pytest.mark.timeout(60)
# Small frames, so that five at 50 fps cross loopback Zenoh without a drop.
SMALL = CameraSettings(
    id="cam0",
    source={"type": "images", "path": "unused"},  # the tests hand the service their own source
    calibration={"camera_id": "cam0", "width": 8, "height": 8, "fx": 8, "fy": 8, "cx": 4, "cy": 4},
)


class CountedFrames(FrameSource):
    """Five small black frames at 50 fps (of SMALL's size: the camera service refuses frames of
    another size than its calibration's); counts how many were read."""

    def __init__(self) -> None:
        self.reads = 0

    def open(self) -> None:
        pass

    @property
    def fps(self) -> float:
        return 50.0

    def read(self) -> CapturedFrame | None:
        if self.reads >= 5:
            return None
        self.reads += 1
        return CapturedFrame(np.zeros((8, 8, 3), np.uint8), time.time_ns())


@pytest.fixture
def network():
    with loopback_zenoh(2) as clients:
        yield clients


def start_camera(session, start):
    runtime = ServiceRuntime(session, "camera", "cam0", camera_scope="cam0")
    source = CountedFrames()
    service = CameraService(runtime, SMALL, source, start=start)
    runtime.start()
    thread = threading.Thread(target=service.run, daemon=True)
    thread.start()
    return runtime, source, thread


def wait_until(predicate, timeout_s=10.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.02)
    return False


def test_the_first_frame_waits_for_the_detector_and_its_subscription(network, caplog):
    camera_session, detector_session = network
    caplog.set_level(logging.INFO, logger="fleetsight.camera")
    runtime, source, thread = start_camera(camera_session, StartCondition(("detector",), 30))
    assert wait_until(lambda: runtime.detail == "waiting for detector")
    assert runtime.state == "starting"
    time.sleep(0.5)
    assert source.reads == 0
    detector = ServiceRuntime(detector_session, "detector", "d1")
    detector.start()  # the token first, as fleetsight.runner does ...
    time.sleep(0.5)
    assert source.reads == 0, "a frame went out before the detector subscribed to frames"
    received = []
    subscriber = detector_session.declare_subscriber(  # ... then the subscription
        "fleetsight/cam0/frame", lambda sample: received.append(sample)
    )
    assert wait_until(lambda: len(received) == 5), f"{len(received)} of 5 frames"
    assert "camera cam0: waiting up to 30 s for detector to be alive" in caplog.text
    assert "camera cam0: detector alive; starting" in caplog.text
    subscriber.undeclare()
    detector.close()
    runtime.close()
    thread.join(timeout=5)


def test_it_starts_anyway_after_its_timeout(network, caplog):
    camera_session, _ = network
    runtime, source, thread = start_camera(camera_session, StartCondition(("tracker",), 0.5))
    started = time.monotonic()
    assert wait_until(lambda: source.reads == 5)
    assert time.monotonic() - started >= 0.4
    assert "camera cam0: still no tracker after 0.5 s; starting anyway" in caplog.text
    runtime.close()
    thread.join(timeout=5)


def test_it_stops_waiting_when_asked_to_stop(network):
    camera_session, _ = network
    runtime, source, thread = start_camera(camera_session, StartCondition(("pose",), 30))
    assert wait_until(lambda: runtime.detail == "waiting for pose")
    runtime.close()
    thread.join(timeout=5)
    assert not thread.is_alive() and source.reads == 0


def settings_with(source, **sections) -> FleetSightSettings:
    # A real camera needs a calibration (the default one's numbers will do here).
    camera = {"id": "cam0", "source": source, "calibration": {"camera_id": "cam0"}}
    return FleetSightSettings(cameras=[camera], **sections)


def test_what_each_source_waits_for():
    images = {"type": "images", "path": "/data/run1"}
    settings = settings_with(images)
    assert _file_source_start(settings, settings.cameras[0]) == StartCondition(
        ("detector", "pose", "tracker"), 60.0
    )
    boxes = settings_with(images, tracker={"input": "detections"})
    assert _file_source_start(boxes, boxes.cameras[0]).wait_for == ("detector", "tracker")
    chosen = settings_with(
        {
            "type": "video",
            "path": "a.mp4",
            "wait_for": ["detector", "gateway"],
            "start_timeout_s": 5,
        }
    )
    assert _file_source_start(chosen, chosen.cameras[0]) == StartCondition(
        ("detector", "gateway"), 5.0
    )
    at_once = settings_with({**images, "wait_for": []})
    assert _file_source_start(at_once, at_once.cameras[0]).wait_for == ()
    for live in ({"type": "device"}, {"type": "sim"}, {"type": "synthetic"}):
        settings = settings_with(live)
        assert _file_source_start(settings, settings.cameras[0]) is None
