"""/v1/cameras/{id}, /v1/robots (GET and PUT), /metrics, stale cameras over REST."""

import copy
import time

import pytest
from fastapi.testclient import TestClient
from support import service_status

from fleetsight.gateway.app import create_app
from fleetsight.gateway.state import LiveState
from fleetsight.pose.registry_watcher import RegistryWatcher
from fleetsight.proto.messages import Stage, Track, TrackSet, Transform
from fleetsight.settings import FleetSightSettings

CALIBRATION = {
    "camera_id": "lab",
    "width": 1280,
    "height": 720,
    "K": [[900.0, 0.0, 640.0], [0.0, 905.0, 360.0], [0.0, 0.0, 1.0]],
    "dist": [0.1, -0.2, 0.001, 0.002, 0.05],
    "T_world_camera": [[1, 0, 0, 0.5], [0, -1, 0, 1.0], [0, 0, -1, 3.0], [0, 0, 0, 1]],
}


def settings(**sections) -> FleetSightSettings:
    return FleetSightSettings.model_validate(sections)


def tracks(camera="cam0", capture_ns=None, stages=()) -> TrackSet:
    return TrackSet(
        camera_id=camera,
        seq=1,
        capture_ns=capture_ns or time.time_ns(),
        tracker="test",
        frame_id="world",
        stages=list(stages),
        tracks=[
            Track(
                track_id=1,
                class_id=0,
                class_name="mecanum_arm",
                state="confirmed",
                pose=Transform(translation_m=[0, 0, 0], rotation_xyzw=[0, 0, 0, 1]),
                age=1,
                hits=1,
                time_since_update=0,
            )
        ],
    )


def test_a_real_cameras_calibration_and_delivery():
    config = settings(
        cameras=[{"id": "lab", "source": {"type": "device"}, "calibration": CALIBRATION}]
    )
    state = LiveState()
    with TestClient(create_app(config, state=state)) as client:
        state.put_status(service_status("camera", "lab", camera="lab", fps=29.5))
        state.put_tracks(tracks("lab"))
        body = client.get("/v1/cameras/lab").json()
    assert body["source"] == "device" and (body["width"], body["height"]) == (1280, 720)
    assert body["intrinsics"] == {"fx": 900.0, "fy": 905.0, "cx": 640.0, "cy": 360.0}
    assert body["distortion"] == [0.1, -0.2, 0.001, 0.002, 0.05]
    assert body["world_pose"]["translation_m"] == [0.5, 1.0, 3.0]
    assert body["world_pose"]["rotation_xyzw"] == pytest.approx([1.0, 0.0, 0.0, 0.0])
    assert body["fps"] == 29.5 and body["stale"] is False and 0 <= body["age_ms"] < 5000
    assert "config" in body["calibration_source"]


def test_a_sim_camera_and_an_unknown_one():
    with TestClient(create_app(settings(), state=LiveState())) as client:
        sim = client.get("/v1/cameras/cam0").json()
        missing = client.get("/v1/cameras/cam9")
    assert sim["source"] == "sim" and sim["K"][2] == [0.0, 0.0, 1.0]
    assert sim["stale"] is None and sim["age_ms"] is None  # never heard from
    assert missing.status_code == 404 and "cameras: cam0" in missing.json()["message"]


def test_a_silent_camera_is_stale_not_live():
    # Long enough that the first request lands before it on a loaded machine.
    config = settings(gateway={"stale_camera_s": 1.0})
    state = LiveState()
    with TestClient(create_app(config, state=state)) as client:
        state.put_tracks(tracks("cam0"))
        assert client.get("/v1/tracks").json()["count"] == 1
        time.sleep(1.1)
        body = client.get("/v1/tracks").json()
        one = client.get("/v1/tracks/1").json()
        camera = client.get("/v1/cameras/cam0").json()
    assert body["count"] == 0 and body["sets"] == []
    assert body["stale"][0]["camera_id"] == "cam0" and body["stale"][0]["silent_s"] >= 1.0
    assert one["stale"] is True and camera["stale"] is True


@pytest.fixture
def editable(tmp_path):
    path = tmp_path / "robots.json"
    config = settings(pose={"registry_file": str(path)})
    with TestClient(create_app(config, state=LiveState())) as client:
        yield client, path


def test_the_registry_and_what_the_detector_knows(editable):
    client, _ = editable
    listing = client.get("/v1/robots").json()
    assert [r["name"] for r in listing["robots"]] == [
        "mecanum_arm",
        "mecanum_standard",
        "omni_3wheel",
    ]
    assert listing["editable"] is True
    assert [c["name"] for c in listing["detector"]["classes"]] == [
        "mecanum_arm",
        "mecanum_standard",
        "omni_3wheel",
    ]
    one = client.get("/v1/robots/omni_3wheel").json()
    assert len(one["robot"]["keypoints"]) == 22 and one["detector"]["knows_this_type"] is True
    assert client.get("/v1/robots/tank").status_code == 404


def test_put_edits_a_type_and_the_pose_service_takes_it_up(editable):
    client, path = editable
    watcher = RegistryWatcher(path, poll_interval_s=0.0)
    before = watcher.current().by_name("omni_3wheel").keypoints_xyz()
    robot = client.get("/v1/robots/omni_3wheel").json()["robot"]
    robot["keypoints"][0]["xyz"] = [0.5, 0.0, 0.25]
    answer = client.put("/v1/robots/omni_3wheel", json=robot)
    assert answer.status_code == 200, answer.text
    assert answer.json()["created"] is False and path.exists()
    after = watcher.current().by_name("omni_3wheel").keypoints_xyz()
    assert after[0].tolist() == [0.5, 0.0, 0.25] and before[0].tolist() != [0.5, 0.0, 0.25]
    assert watcher.reloads == 1 and watcher.error is None
    assert client.get("/v1/robots/omni_3wheel").json()["robot"]["keypoints"][0]["xyz"] == [
        0.5,
        0.0,
        0.25,
    ]


def test_a_new_type_is_added_and_the_answer_says_the_detector_cannot_find_it(editable):
    client, _ = editable
    robot = copy.deepcopy(client.get("/v1/robots/omni_3wheel").json()["robot"])
    robot.update(name="omni_big", class_id=3)
    answer = client.put("/v1/robots/omni_big", json=robot).json()
    assert answer["created"] is True and answer["detector"]["knows_this_type"] is False
    assert "trained on" in answer["detector"]["note"]
    assert [r["class_id"] for r in client.get("/v1/robots").json()["robots"]] == [0, 1, 2, 3]


@pytest.mark.parametrize(
    "change, path_name, status, fragment",
    [
        ({"class_id": 1}, "omni_3wheel", 400, "has class_id 2"),
        ({"name": "omni_new", "class_id": 7}, "omni_new", 400, "next class id, 3"),
        ({}, "other", 400, "the path names 'other'"),
        ({"keypoints": []}, "omni_3wheel", 422, "expected 22 keypoints"),
        ({"colour": "red"}, "omni_3wheel", 422, "colour"),
        ({"primitives_": 1}, "omni_3wheel", 422, "primitives_"),
    ],
)
def test_bad_robot_types_are_refused_with_the_reason(editable, change, path_name, status, fragment):
    client, path = editable
    robot = {**client.get("/v1/robots/omni_3wheel").json()["robot"], **change}
    answer = client.put(f"/v1/robots/{path_name}", json=robot)
    assert answer.status_code == status and fragment in answer.json()["message"], answer.text
    assert not path.exists()  # nothing written


def test_oversized_or_malformed_bodies_and_an_uneditable_registry(editable):
    client, _ = editable
    big = client.put(
        "/v1/robots/omni_3wheel",
        content=b"{" + b" " * 70_000 + b"}",
        headers={"content-type": "application/json"},
    )
    assert big.status_code == 413 and "at most 65536 bytes" in big.json()["message"]
    broken = client.put(
        "/v1/robots/omni_3wheel", content=b"{not json", headers={"content-type": "application/json"}
    )
    assert broken.status_code == 422 and "not JSON" in broken.json()["message"]
    with TestClient(create_app(settings(), state=LiveState())) as fixed:
        robot = fixed.get("/v1/robots/omni_3wheel").json()["robot"]
        answer = fixed.put("/v1/robots/omni_3wheel", json=robot)
    assert answer.status_code == 409 and "pose.registry_file" in answer.json()["message"]


def test_a_405_names_every_method_of_the_path(editable):
    client, _ = editable
    answer = client.delete("/v1/robots/omni_3wheel")
    assert answer.status_code == 405 and answer.headers["allow"] == "GET, PUT"


def test_metrics(editable):
    client, _ = editable
    state: LiveState = client.app.state.gateway.live
    now = time.time_ns()
    stage = Stage(name="detector", start_ns=now - 30 * 10**6, end_ns=now - 10 * 10**6)
    state.put_tracks(tracks("cam0", capture_ns=now - 50 * 10**6, stages=[stage]))
    state.put_status(
        service_status("pose", "cam0", camera="cam0", fps=12.5).model_copy(
            update={"rejected": 3, "rejected_by_reason": {"no_calibration": 3}}
        )
    )
    state.set_alive("pose", "cam0", True)
    client.get("/v1/tracks", params={"frame": "ecef"})  # a 400
    text = client.get("/metrics").text
    expected = [
        'fleetsight_stage_messages_total{stage="detector",topic="tracks"} 1.0',
        'fleetsight_stage_latency_seconds_bucket{le="0.02",stage="detector",topic="tracks"} 1.0',
        'fleetsight_message_age_seconds_count{topic="tracks"} 1.0',
        'fleetsight_service_fps{camera="cam0",instance="cam0",service="pose"} 12.5',
        'fleetsight_service_alive{camera="cam0",instance="cam0",service="pose"} 1.0',
        'fleetsight_service_rejected_total{camera="cam0",instance="cam0",reason="no_calibration",'
        'service="pose"} 3.0',
        'fleetsight_camera_stale{camera="cam0"} 0.0',
        'fleetsight_http_rejected_total{code="400"} 1.0',
        "fleetsight_history_samples 1.0",
    ]
    for line in expected:
        assert line in text, line
    names = {line.split("{")[0].split(" ")[0] for line in text.splitlines() if line[:1] != "#"}
    assert all(name.startswith("fleetsight_") for name in names), names
