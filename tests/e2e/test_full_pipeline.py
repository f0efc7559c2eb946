"""The demo's default pipeline as real processes: the arena camera, the keypoint network and its
refiner, PnP-FT and DeepSORT on the floor. Looser checks than the simple pipeline's: this one
learns from pixels."""

import time

import pytest
from support import FULL_PIPELINE

from fleetsight.settings import FleetSightSettings

pytestmark = pytest.mark.timeout(240)


def test_the_full_pipeline_is_the_default():
    settings = FleetSightSettings()
    assert settings.cameras[0].source.type == FULL_PIPELINE["cameras"][0]["source"]["type"]
    assert settings.detector.model.type == "network" and settings.pose.solver.type == "pnp_ft"
    assert settings.tracker.algorithm.type == "deepsort"


def test_full_pipeline_tracks_the_arena_robots_on_the_floor_with_stable_ids(system_factory):
    system = system_factory(**FULL_PIPELINE)
    confirmed = lambda: [t for t in system.tracks() if t["state"] == "confirmed"]  # noqa: E731
    system.wait_for(lambda: len(confirmed()) >= 4, 150, "four confirmed tracks of arena robots")
    track_set = system.get("/v1/tracks")["sets"][0]
    assert track_set["frame_id"] == "world" and track_set["tracker"] == "deepsort"
    assert [s["name"] for s in track_set["stages"]] == ["camera", "detector", "pose", "tracker"]
    poses = system.get("/v1/poses")["sets"][0]
    assert poses["solver"] == "pnp_ft" and len(poses["poses"]) >= 4
    assert all(abs(p["world"]["translation_m"][2]) < 0.05 for p in poses["poses"]), (
        "robots float off the floor"
    )
    first_ids = {t["track_id"] for t in confirmed()}
    time.sleep(5)
    later_ids = {t["track_id"] for t in confirmed()}
    assert len(first_ids & later_ids) >= 4, (
        f"IDs churned: {sorted(first_ids)} -> {sorted(later_ids)}"
    )
