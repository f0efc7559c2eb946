"""Fast manoeuvres (issue 13): a box or a robot that reverses or turns sharply keeps its ID, where
the constant-velocity filter with fixed noise (adaptive noise off) loses it."""

import numpy as np
import pytest
from deepsort_builders import box, robot, run

from fleetsight.tracker.deepsort.settings import AdaptiveNoiseSettings

# Image space switches the adaptive noise by the measured pace by default, world space keeps the
# fixed noise (docs/tracker.md, "Pace"); docs/tracker_pace.yaml turns it on always, as here.
ADAPTIVE_NOISE = {"adaptive_noise": AdaptiveNoiseSettings()}
# The fixed noise of old: no adaptation, no camera-motion prior.
FIXED_NOISE = {"adaptive_noise": AdaptiveNoiseSettings(enabled=False), "camera_motion_prior": False}
ADAPTIVE_FLOOR_NOISE = {"adaptive_noise": AdaptiveNoiseSettings(manoeuvre_needs_persistence=False)}


def confirmed_ids(results) -> set[int]:
    return {
        t.track_id
        for r in results
        for t in r.tracks
        if t.state == "confirmed" and t.time_since_update == 0
    }


def box_path(step_px: float, manoeuvre: str, frames: int = 80) -> list[np.ndarray]:
    """Centres of a box driving right at step_px per frame, then (half-way) reversing or turning
    90 degrees down, between two frames."""
    turned = {"reverse": (-step_px, 0.0), "turn": (0.0, step_px)}[manoeuvre]
    centre, centres = np.array([300.0, 300.0]), []
    for frame in range(frames):
        centre = centre + (np.array([step_px, 0.0]) if frame < frames // 2 else turned)
        centres.append(centre)
    return centres


def robot_path(speed_mps: float, manoeuvre: str, fps: float, frames: int = 60):
    """(x, y, yaw) of a robot driving along +x, then reversing or turning 90 degrees at 6 rad/s."""
    poses, position, yaw, direction = [], np.zeros(2), 0.0, 1.0
    for frame in range(frames):
        if frame >= frames // 2:
            if manoeuvre == "reverse":
                direction = -1.0
            else:
                yaw = min(yaw + 6.0 / fps, np.pi / 2)
        heading = np.array([np.cos(yaw), np.sin(yaw)])
        position = position + direction * speed_mps / fps * heading
        poses.append((position[0], position[1], yaw))
    return poses


@pytest.mark.parametrize("manoeuvre", ["reverse", "turn"])
def test_a_box_that_reverses_or_turns_between_frames_keeps_its_id(image_tracker, manoeuvre):
    # 5 px per frame on a 40 x 100 px box: 150 px/s, a brisk walk seen from close by.
    frames = [[box(cx, cy)] for cx, cy in box_path(5.0, manoeuvre)]
    assert confirmed_ids(run(image_tracker(image=ADAPTIVE_NOISE), frames)) == {1}
    assert len(confirmed_ids(run(image_tracker(image=FIXED_NOISE), frames))) > 1


@pytest.mark.parametrize("manoeuvre", ["reverse", "turn"])
def test_a_robot_that_reverses_or_turns_at_speed_keeps_its_id(world_tracker, manoeuvre):
    frames = [[robot(x, y, yaw)] for x, y, yaw in robot_path(2.0, manoeuvre, fps=30.0)]
    assert confirmed_ids(run(world_tracker(world=ADAPTIVE_FLOOR_NOISE), frames)) == {1}


def test_a_robot_reversing_at_2_mps_needs_the_adaptive_noise(world_tracker):
    frames = [[robot(x, y, yaw)] for x, y, yaw in robot_path(2.0, "reverse", fps=30.0)]
    assert len(confirmed_ids(run(world_tracker(), frames))) > 1


def test_the_noise_scale_grows_through_a_manoeuvre_and_shrinks_back(image_tracker):
    tracker = image_tracker(image=ADAPTIVE_NOISE)
    scales = []
    for frame in box_path(5.0, "reverse", frames=140):
        run(tracker, [[box(*frame)]], start=len(scales))
        scales.append(tracker.tracks[0].noise_scale[0])
    before, peak, after = scales[60], max(scales[70:90]), scales[-1]
    assert before == pytest.approx(1.0)
    assert peak > 2.0
    assert after < 1.5


MEASURED_PACE = {
    "adaptive_noise": AdaptiveNoiseSettings(activation="measured_pace", pace_window=50)
}


def crowd(jerk_px: float, frames: int = 120, seed: int = 0) -> list[list]:
    """Six boxes 150 px apart walking right at 2 px per frame, each changing its own velocity by
    N(0, jerk_px) px per frame (independently: a common motion would be the camera's), the
    centres jittered by 1 px (a detector's noise)."""
    rng = np.random.default_rng(seed)
    centres = np.stack([100.0 + 150.0 * np.arange(6), np.full(6, 400.0)], axis=1)
    velocities = np.tile([2.0, 0.0], (6, 1))
    scene = []
    for _ in range(frames):
        velocities += rng.normal(0.0, jerk_px, velocities.shape)
        velocities = np.clip(velocities, -12.0, 12.0)
        centres += velocities
        seen = centres + rng.normal(0.0, 1.0, centres.shape)
        scene.append([box(cx, cy) for cx, cy in seen])
    return scene


def test_at_a_calm_pace_the_measured_pace_keeps_the_fixed_noise_exactly(image_tracker):
    frames = crowd(jerk_px=0.0)
    measured = image_tracker(image=MEASURED_PACE)
    fixed = image_tracker(image=FIXED_NOISE)
    for a, b in zip(run(measured, frames), run(fixed, frames), strict=True):
        assert [t.model_dump() for t in a.tracks] == [t.model_dump() for t in b.tracks]
    assert not measured.adapting


def test_an_erratic_scene_switches_the_adaptive_noise_on_and_keeps_more_ids(image_tracker):
    frames = crowd(jerk_px=1.0)
    measured = image_tracker(image=MEASURED_PACE)
    early = run(measured, frames[:5])
    assert not measured.adapting  # too few matches measured yet
    results = early + run(measured, frames[5:], start=5)
    assert measured.adapting
    fixed = run(image_tracker(image=FIXED_NOISE), frames)
    assert len(confirmed_ids(results)) <= 8
    assert len(confirmed_ids(fixed)) > 2 * len(confirmed_ids(results))
