"""Input checks: observation validation, frame order, the gallery's cosine distance."""

import math

import numpy as np
import pytest

from fleetsight.proto.messages import Pose, Transform
from fleetsight.tracker.deepsort.bookkeeping import FrameClock, FrameRejected
from fleetsight.tracker.deepsort.gallery import AppearanceGallery
from fleetsight.tracker.deepsort.observation import (
    InvalidObservation,
    Observation,
    build_observations,
)


@pytest.mark.parametrize(
    "box, reason",
    [
        ([math.nan, 0, 10, 10], "non_finite"),
        ([0, 0, math.inf, 10], "non_finite"),
        ([10, 0, 0, 10], "negative_box"),
        ([0, 0, 5, 0], "degenerate_box"),
        ([0, 0, 1], "wrong_shape"),
        (["a", 0, 1, 1], "not_numeric"),
    ],
)
def test_bad_boxes_are_refused_with_their_reason(box, reason):
    with pytest.raises(InvalidObservation) as refusal:
        Observation.from_box_xyxy(box)
    assert refusal.value.reason == reason


@pytest.mark.parametrize(
    "fields, reason",
    [
        ({"class_id": -1}, "unknown_class"),
        ({"score": 1.5}, "bad_score"),
        ({"embedding": [0.0, 0.0]}, "bad_embedding"),
        ({"embedding": [math.nan, 1.0]}, "bad_embedding"),
    ],
)
def test_bad_fields_are_refused(fields, reason):
    with pytest.raises(InvalidObservation) as refusal:
        Observation.from_box_xyxy([0, 0, 10, 20], **fields)
    assert refusal.value.reason == reason


def test_negative_mot_width_is_refused():
    with pytest.raises(InvalidObservation, match="negative"):
        Observation.from_box_xywh([5, 5, -3, 10])


def test_box_becomes_centre_aspect_height_and_embedding_is_normalised():
    observation = Observation.from_box_xyxy([10, 20, 30, 60], embedding=[3.0, 4.0])
    np.testing.assert_allclose(observation.measurement, [20, 40, 0.5, 40])
    np.testing.assert_allclose(observation.embedding, [0.6, 0.8])


def test_pose_without_world_transform_is_refused_and_covariance_sets_noise():
    camera = Transform(translation_m=[0, 0, 1], rotation_xyzw=[0, 0, 0, 1])
    with pytest.raises(InvalidObservation, match="world"):
        Observation.from_pose(
            Pose(detection_index=0, class_id=0, class_name="a", score=1, camera=camera)
        )
    covariance = np.diag([0.01, 0.04, 0.09, 1, 1, 0.25]).tolist()
    pose = Pose(
        detection_index=0,
        class_id=0,
        class_name="a",
        score=1,
        camera=camera,
        world=camera,
        covariance=covariance,
    )
    np.testing.assert_allclose(Observation.from_pose(pose).measurement_std, [0.1, 0.2, 0.5, 0.3])


def test_build_observations_counts_refusals_and_keeps_the_rest():
    boxes = [[0, 0, 10, 10], [math.nan, 0, 1, 1], [5, 5, 1, 1]]
    observations, rejected = build_observations(boxes, Observation.from_box_xyxy)
    assert rejected == {"non_finite": 1, "negative_box": 1}
    assert [o.measurement.tolist() for o in observations] == [[5.0, 5.0, 1.0, 10.0]]


@pytest.mark.parametrize(
    "frames, reason",
    [
        ([(1, 0.0), (1, 0.0)], "duplicate"),
        ([(5, 1.0), (4, 0.9)], "out_of_order"),
        ([(5, 1.0), (6, 0.5)], "time_backwards"),
        ([(5, 1.0), (6, math.nan)], "non_finite_time"),
    ],
)
def test_frame_clock_refuses_frames_that_would_corrupt_the_filter(frames, reason):
    clock = FrameClock()
    clock.advance(*frames[0], max_interval_s=5.0)
    with pytest.raises(FrameRejected) as refusal:
        clock.advance(*frames[1], max_interval_s=5.0)
    assert refusal.value.reason == reason
    assert (clock.last_seq, clock.last_time_s) == frames[0]


@pytest.mark.parametrize(
    "second, dt, notes",
    [
        ((2, 1.1), pytest.approx(0.1), []),
        ((0, 1.2), pytest.approx(0.2), ["resequenced"]),
        ((3, 100.0), 5.0, ["long_gap"]),
    ],
)
def test_frame_clock_intervals_and_notes(second, dt, notes):
    clock = FrameClock()
    assert clock.advance(1, 1.0, max_interval_s=5.0) == (0.0, [])
    assert clock.advance(*second, max_interval_s=5.0) == (dt, notes)


def test_gallery_keeps_the_last_L_and_takes_the_smallest_cosine_distance():
    gallery = AppearanceGallery(2)
    for vector in ([1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]):
        gallery.add(np.array(vector))
    assert len(gallery) == 2
    np.testing.assert_allclose(
        gallery.cosine_distances(np.array([[1.0, 0.0], [0.0, 1.0]])), [1.0, 0.0]
    )


def test_gallery_without_embeddings_or_of_another_dimension_knows_nothing():
    assert np.isnan(AppearanceGallery(3).cosine_distances(np.array([[1.0, 0.0]]))).all()
    gallery = AppearanceGallery(3, [np.array([1.0, 0.0, 0.0])])
    assert np.isnan(gallery.cosine_distances(np.array([[1.0, 0.0]]))).all()


def test_boxes_in_bulk_become_the_same_observations_as_one_by_one():
    from fleetsight.tracker.deepsort.observation import observations_from_boxes

    boxes = np.array(
        [
            [10, 20, 50, 100],
            [0, 0, 0, 5],
            [5, 5, 3, 9],
            [np.nan, 0, 1, 1],
            [1, 2, 3, 4],
            [7, 7, 9, 9],
        ],
        dtype=float,
    )
    scores = np.array([0.9, 0.5, 0.5, 0.5, 1.5, 0.3])
    observations, rejected = observations_from_boxes(boxes, scores)
    assert rejected == {"degenerate_box": 1, "negative_box": 1, "non_finite": 1, "bad_score": 1}
    expected = [Observation.from_box_xyxy(boxes[k], score=scores[k]) for k in (0, 5)]
    assert len(observations) == 2
    for got, want in zip(observations, expected, strict=True):
        assert np.allclose(got.measurement, want.measurement) and np.allclose(
            got.box_xyxy, want.box_xyxy
        )
        assert (got.score, got.class_id, got.embedding) == (want.score, want.class_id, None)


def test_a_poses_own_noise_is_floored_in_world_space_only():
    from fleetsight.tracker.deepsort.settings import ImageSpaceSettings, WorldSpaceSettings
    from fleetsight.tracker.deepsort.spaces import make_space, observation_stds

    world = make_space(
        "world", ImageSpaceSettings(), WorldSpaceSettings(pose_std_floor_fraction=0.5)
    )
    confident = Observation(
        0, "r", 0.9, np.zeros(4), measurement_std=np.array([0.001, 0.001, 0.001, 0.03])
    )
    (stds,) = observation_stds(world, [confident], confident.measurement[None])
    assert np.allclose(
        stds, [0.01, 0.01, 0.05, 0.03]
    )  # half the defaults (0.02, 0.02, 0.1, 0.02), or its own
    image = make_space("image", ImageSpaceSettings(), WorldSpaceSettings())
    tight = Observation(
        0, "r", 0.9, np.array([100.0, 100.0, 0.5, 80.0]), measurement_std=np.full(4, 1e-3)
    )
    assert np.allclose(observation_stds(image, [tight], tight.measurement[None])[0], 1e-3)
