"""The pose service process with PnP-FT: this test plays the detector with the arena's true
keypoints and checks the world poses the service publishes."""

import json
import time

import numpy as np
import pytest

from fleetsight.arena.scene import Arena
from fleetsight.common.codec import encode_message
from fleetsight.common.settings import ZenohSettings
from fleetsight.common.zenoh_session import open_session
from fleetsight.proto.messages import Detection, DetectionSet, PoseSet

pytestmark = pytest.mark.timeout(120)
ARENA = {"seed": 4, "camera": {"height_m": 1.5}}


def detections_from_truth(truth) -> list[Detection]:
    detections = []
    for robot in truth.in_view():
        confidence = np.where(
            robot.visibility == 2, 0.95, np.where(robot.visibility == 1, 0.2, 0.0)
        )
        pixels = np.nan_to_num(robot.keypoints_px, nan=0.0)
        x, y, w, h = robot.bbox_xywh
        detections.append(
            Detection(
                class_id=robot.class_id,
                class_name=robot.class_name,
                score=0.9,
                box_xyxy=[x, y, x + w, y + h],
                keypoints=[
                    [float(px), float(py), float(c)]
                    for (px, py), c in zip(pixels, confidence, strict=True)
                ],
            )
        )
    return detections


def test_pnp_ft_poses_from_a_real_pose_process(system_factory):
    system = system_factory(
        cameras=[{"id": "cam0", "source": {"type": "sim", "arena": ARENA}}],
        pose={"solver": {"type": "pnp_ft"}},
        supervisor={"services": ["pose", "tracker", "gateway"]},
    )
    system.wait_for(
        lambda: {"pose", "tracker"} <= set(system.health_pids()), 60, "pose and tracker"
    )
    session = open_session(ZenohSettings(connect=[system.router_endpoint]))
    received: dict[int, dict] = {}
    subscriber = session.declare_subscriber(
        "fleetsight/cam0/poses",
        lambda s: received.setdefault(
            json.loads(s.payload.to_bytes())["seq"], json.loads(s.payload.to_bytes())
        ),
    )
    time.sleep(0.5)
    arena = Arena.from_config(ARENA)
    truths = {}
    try:
        for frame in range(0, 40, 4):
            truth = arena.truth(frame)
            truths[frame] = truth
            message = DetectionSet(
                camera_id="cam0",
                seq=frame,
                capture_ns=time.time_ns(),
                image_width=640,
                image_height=480,
                detector="truth",
                detections=detections_from_truth(truth),
            )
            session.put("fleetsight/cam0/detections", encode_message(message))
            time.sleep(0.15)
        system.wait_for(lambda: len(received) == len(truths), 15, "a PoseSet per frame")
    finally:
        subscriber.undeclare()
        session.close()
    errors = []
    for frame, truth in truths.items():
        poses = PoseSet.model_validate(received[frame])
        assert poses.solver == "pnp_ft"
        robots = truth.in_view()
        for pose in poses.poses:
            true_position = robots[pose.detection_index].T_world_robot[:3, 3]
            errors.append(np.linalg.norm(np.asarray(pose.world.translation_m) - true_position))
        assert len(poses.poses) + len(poses.failures) == len(robots)
    assert len(errors) >= 30 and np.median(errors) < 0.01
