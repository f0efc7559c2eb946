"""`fleetsight up` as real processes on loopback Zenoh: data, restarts, clean shutdown."""

import ast
import itertools
import json
import os
import re
import signal
import subprocess
import sys
import time

import pytest
from support import REPO, alive, clean_environment, descendants
from websockets.sync.client import connect

pytestmark = pytest.mark.timeout(120)
SERVICES = {"router", "camera", "detector", "pose", "tracker", "gateway"}


@pytest.fixture(scope="module")
def system(module_systems):
    running = module_systems.start()
    running.wait_for(lambda: len(running.tracks()) >= 5, 60, "five tracks at the gateway")
    running.time_to_first_tracks_s = time.monotonic() - running.started
    return running


def test_tracks_arrive_over_rest(system):
    tracks = system.tracks()
    assert len(tracks) == 5 and all(t["state"] == "confirmed" for t in tracks)
    assert len({t["track_id"] for t in tracks}) == 5
    track_set = system.get("/v1/tracks")["sets"][0]
    assert [s["name"] for s in track_set["stages"]] == ["camera", "detector", "pose", "tracker"]
    assert track_set["frame_id"] == "world"
    assert (
        system.get(f"/v1/tracks/{tracks[0]['track_id']}")["track"]["track_id"]
        == tracks[0]["track_id"]
    )
    assert system.get("/v1/poses")["count"] == 5


def test_every_service_is_alive_and_reporting(system):
    health = system.wait_for(
        lambda: (h := system.get("/v1/health"))["status"] == "ok" and len(h["services"]) == 6 and h,
        15,
        "every service healthy",
    )
    assert {row["service"] for row in health["services"]} == SERVICES
    # Correctness, not speed (a loaded machine runs the chain slower): frames keep flowing through
    # the detector and the camera, and no service refuses or fails on any of them.
    detector = _status(health, "detector")
    assert detector["processed"] > 0 and detector["fps"] > 0
    camera = system.get("/v1/cameras")["cameras"][0]
    assert camera["camera_id"] == "cam0" and camera["fps"] > 0 and camera["age_ms"] >= 0
    later = system.wait_for(
        lambda: (
            (h := system.get("/v1/health"))
            and _status(h, "detector")["processed"] > detector["processed"]
            and h
        ),
        15,
        "the detector processing more frames",
    )
    assert system.wait_for(
        lambda: system.get("/v1/cameras")["cameras"][0]["last_seq"] > camera["last_seq"],
        15,
        "newer frames from the camera",
    )
    for row in later["services"]:
        status = row["status"]
        assert status["rejected"] == 0 and status["errors"] == 0, (row["service"], status)


def _status(health: dict, service: str) -> dict:
    return next(row for row in health["services"] if row["service"] == service)["status"]


def test_tracks_arrive_over_websocket(system):
    url = system.url.replace("http", "ws") + "/v1/stream/tracks?camera=cam0&max_rate_hz=10"
    with connect(url, open_timeout=10) as socket:
        messages = [json.loads(socket.recv(timeout=10)) for _ in range(5)]
    seqs = [m["data"]["seq"] for m in messages]
    assert all(m["type"] == "tracks" and len(m["data"]["tracks"]) == 5 for m in messages)
    assert seqs == sorted(seqs) and len(set(seqs)) == 5
    # The client is told what it missed, consistently: how many depends on the machine's speed
    # (the rate limit itself is tested in tests/unit/gateway), so only the accounting is checked.
    for previous, message in itertools.pairwise(messages):
        skipped = message["data"]["seq"] - previous["data"]["seq"] - 1
        assert 0 <= message["dropped"] <= skipped, (previous, message)
        assert message["dropped_total"] == previous["dropped_total"] + message["dropped"]


def test_plain_zenoh_client_receives_valid_tracks(system):
    script = REPO / "clients" / "zenoh_example" / "subscribe_tracks.py"
    imported = {
        alias.name.split(".")[0]
        for node in ast.walk(ast.parse(script.read_text()))
        if isinstance(node, (ast.Import, ast.ImportFrom))
        for alias in getattr(node, "names", [])
    }
    imported |= {
        node.module.split(".")[0]
        for node in ast.walk(ast.parse(script.read_text()))
        if isinstance(node, ast.ImportFrom) and node.module
    }
    assert "fleetsight" not in imported
    result = subprocess.run(
        [
            sys.executable,
            str(script),
            "--connect",
            system.router_endpoint,
            "--count",
            "10",
            "--schema",
            str(REPO / "proto" / "schema" / "TrackSet.json"),
        ],
        capture_output=True,
        text=True,
        timeout=60,
        env=clean_environment(),
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert "10 valid TrackSet messages" in result.stdout


def test_a_killed_service_is_restarted_and_data_flows_again(system):
    before = system.health_pids()
    os.kill(before["detector"], signal.SIGKILL)
    system.wait_for(
        lambda: system.health_pids().get("detector", before["detector"]) != before["detector"],
        30,
        "a new detector process",
    )
    seq_after_restart = system.get("/v1/tracks")["sets"][0]["seq"]
    system.wait_for(
        lambda: system.get("/v1/tracks")["sets"][0]["seq"] > seq_after_restart + 10,
        20,
        "tracks flowing again",
    )
    assert "detector exited (killed by SIGKILL); restarting" in system.log()


def test_ctrl_c_stops_everything(system_factory):
    system = system_factory()
    system.wait_for(lambda: len(system.health_pids()) == 6, 60, "six services")
    children = descendants(system.process.pid)
    assert len(children) >= 6
    assert system.stop(signal.SIGINT) == 0
    assert not [pid for pid in children if alive(pid)], "children outlived the supervisor"
    assert "all services stopped" in system.log()


def test_children_die_with_a_killed_supervisor(system_factory):
    system = system_factory()
    system.wait_for(lambda: len(system.health_pids()) == 6, 60, "six services")
    children = descendants(system.process.pid)
    system.stop(signal.SIGKILL)
    deadline = time.monotonic() + 15
    while [pid for pid in children if alive(pid)] and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not [pid for pid in children if alive(pid)], (
        "orphans left after SIGKILL of the supervisor"
    )


def test_a_crash_looping_service_is_left_down_after_its_budget(system_factory):
    system = system_factory(
        cameras=[
            {
                "id": "cam0",
                "source": {"type": "video", "path": "/nonexistent/clip.mp4"},
                "calibration": {"camera_id": "cam0"},  # a real camera needs one to start at all
            }
        ],
        supervisor={"restart": {"max_restarts": 2, "window_s": 60, "backoff_initial_s": 0.1}},
    )
    system.wait_for(
        lambda: "restart budget spent" in system.log(), 60, "the camera's budget to run out"
    )
    assert system.log().count("camera-cam0 exited (exit code 1); restarting") == 2
    assert "video source: no such file /nonexistent/clip.mp4" in system.log()
    system.wait_for(lambda: system.get("/v1/health")["services"], 30, "the gateway")
    assert system.process.poll() is None, "the supervisor gave up on everything"


def test_track_ids_survive_a_tracker_restart(system_factory, tmp_path):
    state_file = tmp_path / "tracker-state.json"
    system = system_factory(tracker={"state_file": str(state_file), "state_save_period_s": 0.5})
    system.wait_for(
        lambda: len([t for t in system.tracks() if t["state"] == "confirmed"]) == 5,
        60,
        "five confirmed tracks",
    )
    before = {t["track_id"] for t in system.tracks()}
    # Tracks can come before the tracker's first status (about 1 Hz) reaches the gateway.
    system.wait_for(lambda: "tracker" in system.health_pids(), 10, "the tracker's status")
    tracker_pid = system.health_pids()["tracker"]
    os.kill(tracker_pid, signal.SIGTERM)  # a clean stop saves the state; the supervisor restarts it
    system.wait_for(
        lambda: system.health_pids().get("tracker", tracker_pid) != tracker_pid,
        30,
        "a new tracker process",
    )
    assert state_file.exists()
    after_seq = system.get("/v1/tracks")["sets"][0]["seq"]
    system.wait_for(
        lambda: system.get("/v1/tracks")["sets"][0]["seq"] > after_seq + 15, 20, "tracks again"
    )
    after = {t["track_id"] for t in system.tracks() if t["state"] == "confirmed"}
    assert after == before, f"IDs changed across the restart: {sorted(before)} -> {sorted(after)}"
    assert "restored 5 tracks of 1 cameras" in system.log()


def test_tracking_image_boxes_without_a_pose_service(system_factory):
    system = system_factory(
        tracker={"input": "detections"},
        supervisor={"services": ["camera", "detector", "tracker", "gateway"]},
    )
    system.wait_for(
        lambda: len([t for t in system.tracks() if t["state"] == "confirmed"]) == 5,
        60,
        "five confirmed image tracks",
    )
    track_set = system.get("/v1/tracks")["sets"][0]
    assert track_set["frame_id"] == "image" and track_set["tracker"] == "deepsort"
    assert all(t["box_xyxy"] is not None for t in track_set["tracks"])
    assert [s["name"] for s in track_set["stages"]] == ["camera", "detector", "tracker"]


@pytest.mark.parametrize(
    ("algorithm", "fps", "detail"),
    [
        ({"type": "glomot"}, 10.0, None),
        ({"type": "auto"}, 4.0, r"cam0: glomot \(keyframes [34]\.\d Hz < 10 Hz\)"),
    ],
    ids=["glomot", "auto"],
)
def test_up_with_glomot_or_auto_delivers_tracks_to_the_gateway(
    system_factory, algorithm, fps, detail
):
    # The real processes with tracker: {algorithm: glomot | auto}; at 4 fps auto picks GLoMOT
    # (DeepSORT tracks the first frames while they measure the rate).
    system = system_factory(
        cameras=[{"id": "cam0", "source": {"type": "synthetic", "fps": fps}}],
        tracker={"algorithm": algorithm},
    )
    track_set = system.wait_for(
        lambda: (
            (s := system.get("/v1/tracks")["sets"])
            and s[0]["tracker"] == "glomot"
            and len([t for t in s[0]["tracks"] if t["state"] == "confirmed"]) == 5
            and s[0]
        ),
        60,
        "five confirmed GLoMOT tracks",
    )
    assert track_set["frame_id"] == "world"
    ids = {t["track_id"] for t in track_set["tracks"] if t["state"] == "confirmed"}
    later = system.wait_for(
        lambda: (s := system.get("/v1/tracks")["sets"][0])["seq"] >= track_set["seq"] + 5 and s,
        30,
        "five more frames",
    )
    assert {t["track_id"] for t in later["tracks"] if t["state"] == "confirmed"} == ids
    if detail is not None:
        status = system.wait_for(
            lambda: next(
                (r["status"] for r in system.get("/v1/health")["services"]
                 if r["service"] == "tracker" and r["status"]), None
            ),
            10,
            "the tracker's status",
        )  # fmt: skip
        assert re.fullmatch(detail, status["detail"]), status["detail"]
