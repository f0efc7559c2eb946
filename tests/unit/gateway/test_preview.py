"""/v1/cameras/{id}/preview.mjpg: frames only while watched, overlays where the pipeline put
them, an MJPEG stream a browser can show."""

import io
import threading
import time

import httpx
import numpy as np
import pytest
import uvicorn
from PIL import Image
from support import free_port

from fleetsight.common.calibration import CameraCalibration
from fleetsight.gateway.app import create_app
from fleetsight.gateway.preview import PreviewFrames
from fleetsight.gateway.preview_render import project_camera, render, world_to_camera
from fleetsight.gateway.state import LiveState
from fleetsight.proto.messages import Detection, DetectionSet, FrameHeader, Pose, PoseSet, Transform
from fleetsight.settings import FleetSightSettings

W, H = 320, 240
CALIBRATION = CameraCalibration(width=W, height=H, fx=300.0, fy=300.0, cx=160.0, cy=120.0)


def header(seq=1, encoding="bgr8"):
    return FrameHeader(
        camera_id="cam0", seq=seq, capture_ns=time.time_ns(), width=W, height=H, encoding=encoding
    )


def grey() -> bytes:
    return np.full((H, W, 3), 40, np.uint8).tobytes()


def test_projection_matches_the_calibration():
    # The default camera looks straight down from 2 m: the world origin is the image centre.
    centre = project_camera(CALIBRATION, world_to_camera(CALIBRATION, np.zeros((1, 3))))[0]
    assert centre == pytest.approx([160.0, 120.0])
    assert np.isnan(project_camera(CALIBRATION, np.array([[0.0, 0.0, -1.0]]))).all()


def test_overlays_are_drawn_where_the_pipeline_put_them():
    detections = DetectionSet(
        camera_id="cam0",
        seq=1,
        capture_ns=1,
        image_width=W,
        image_height=H,
        detector="t",
        detections=[
            Detection(
                class_id=0,
                class_name="r",
                score=0.9,
                box_xyxy=[20, 20, 80, 60],
                keypoints=[[200.0, 50.0, 0.9]],
            )
        ],
    )
    # A robot 1 m in front of the camera, axes aligned with the camera's: x points right.
    pose = Pose(
        detection_index=0,
        class_id=0,
        class_name="r",
        score=0.9,
        camera=Transform(translation_m=[0.0, 0.0, 1.0], rotation_xyzw=[0, 0, 0, 1]),
    )
    poses = PoseSet(camera_id="cam0", seq=1, capture_ns=1, solver="t", poses=[pose])
    jpeg = render(header(), grey(), CALIBRATION, detections=detections, poses=poses)
    image = np.asarray(Image.open(io.BytesIO(jpeg)).convert("RGB")).astype(int)
    assert image.shape == (H, W, 3)
    box_edge, keypoint = image[20, 50], image[50, 200]
    assert box_edge[0] > 180 and box_edge[1] > 150 and box_edge[2] < 100  # yellow box
    assert keypoint[1] > 180 and keypoint[2] > 180 and keypoint[0] < 100  # cyan keypoint
    x_axis = image[120, 180]  # 0.15 m along x at 1 m: pixels 160..205 on row 120
    assert x_axis[0] > 180 and x_axis[1] < 120  # red
    assert abs(image[200, 40] - 40).max() < 12  # untouched background


def test_frames_are_taken_only_while_someone_watches():
    calls = []

    def subscribe(camera_id, frames):
        calls.append(("subscribe", camera_id))
        return lambda: calls.append(("unsubscribe", camera_id))

    frames = PreviewFrames(subscribe)
    frames.put_frame(header(), grey())
    assert frames.latest("cam0") == (None, None)  # nobody watches: not kept
    with frames.watching("cam0"), frames.watching("cam0"):
        frames.put_frame(header(), grey())
        assert frames.latest("cam0")[0] is not None
    assert calls == [("subscribe", "cam0"), ("unsubscribe", "cam0")]
    assert frames.latest("cam0") == (None, None)


@pytest.fixture
def served():
    frames = PreviewFrames()
    app = create_app(FleetSightSettings(), state=LiveState(), preview=frames)
    port = free_port()
    server = uvicorn.Server(uvicorn.Config(app, port=port, log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    while not server.started:
        time.sleep(0.05)
    yield f"http://127.0.0.1:{port}", frames
    server.should_exit = True
    thread.join(timeout=10)


def test_the_mjpeg_stream(served):
    url, frames = served
    stop = threading.Event()

    def camera():
        seq = 0
        while not stop.is_set():
            seq += 1
            frames.put_frame(header(seq), grey())
            time.sleep(0.02)

    feeder = threading.Thread(target=camera, daemon=True)
    feeder.start()
    try:
        with httpx.stream("GET", f"{url}/v1/cameras/cam0/preview.mjpg?frames=3&fps=30") as answer:
            assert answer.headers["content-type"].startswith("multipart/x-mixed-replace")
            body = answer.read()
    finally:
        stop.set()
    parts = [p for p in body.split(b"--fleetsight-frame\r\n") if p]
    assert len(parts) == 3
    for part in parts:
        head, _, jpeg = part.partition(b"\r\n\r\n")
        length = int(head.split(b"Content-Length: ")[1])
        assert Image.open(io.BytesIO(jpeg[:length])).size == (W, H)
    assert frames.watchers("cam0") == 0
    assert httpx.get(f"{url}/v1/cameras/cam7/preview.mjpg").status_code == 404


def test_the_ground_truth_is_drawn_only_when_asked():
    from fleetsight.proto.messages import GroundTruthSet, RobotTruth

    origin = Transform(translation_m=[0, 0, 0], rotation_xyzw=[0, 0, 0, 1])
    truth = GroundTruthSet(
        camera_id="cam0",
        seq=1,
        capture_ns=1,
        robots=[
            RobotTruth(
                robot_id=0,
                class_id=0,
                class_name="r",
                world=origin,
                camera=origin,
                keypoints=[[100.0, 100.0, 2.0]],
                box_xyxy=[200, 150, 300, 220],
            )
        ],
    )
    plain = np.asarray(Image.open(io.BytesIO(render(header(), grey(), None))).convert("RGB"))
    drawn = np.asarray(
        Image.open(io.BytesIO(render(header(), grey(), None, truth=truth))).convert("RGB")
    ).astype(int)
    edge = drawn[150, 250]
    assert edge[0] > 180 and edge[2] > 180 and edge[1] < 100  # magenta
    assert abs(plain[150, 250].astype(int) - 40).max() < 12
