"""Coordinate conventions at the gateway, against hand-worked cases (the default pipeline's real
messages: test_pipeline_conventions.py)."""

import math

import numpy as np
import pytest

from fleetsight.common.geometry import quaternion_from_yaw, rotation_from_quaternion
from fleetsight.gateway.conventions import Convention, UnconvertibleMessage

NORTH_FACING = {"translation_m": [1.0, 2.0, 3.0], "rotation_xyzw": quaternion_from_yaw(math.pi / 2)}


def track(pose=NORTH_FACING, yaw_rate=1.0):
    return {
        "track_id": 1,
        "pose": pose,
        "velocity": {"linear_mps": [0.1, 0.2, 0.0], "angular_radps": [0, 0, yaw_rate]},
        "covariance": None,
    }


def test_native_is_untouched():
    message = {"frame_id": "world", "tracks": [track()]}
    assert Convention().apply(message) is message


def test_ned():
    converted = Convention(frame="ned").apply_track(track(), "world")
    assert converted["pose"]["translation_m"] == pytest.approx([2.0, 1.0, -3.0])
    rotation = rotation_from_quaternion(converted["pose"]["rotation_xyzw"])
    # Facing ENU north is NED yaw 0: the body's forward axis is NED x.
    assert rotation[:, 0] == pytest.approx([1.0, 0.0, 0.0], abs=1e-9)
    assert rotation[:, 2] == pytest.approx([0.0, 0.0, 1.0], abs=1e-9)  # body down is world down
    assert converted["velocity"]["linear_mps"] == pytest.approx([0.2, 0.1, 0.0])
    assert converted["velocity"]["angular_radps"] == pytest.approx([0, 0, -1.0])  # a left turn


def test_unity():
    converted = Convention(frame="unity").apply_track(track(), "world")
    assert converted["pose"]["translation_m"] == pytest.approx([-2.0, 3.0, 1.0])
    rotation = rotation_from_quaternion(converted["pose"]["rotation_xyzw"])
    # Unity's forward is +z; facing ROS +y (left of the world x axis) is Unity -x.
    assert rotation @ np.array([0.0, 0.0, 1.0]) == pytest.approx([-1.0, 0.0, 0.0], abs=1e-9)
    assert rotation @ np.array([0.0, 1.0, 0.0]) == pytest.approx([0.0, 1.0, 0.0], abs=1e-9)
    assert converted["velocity"]["angular_radps"] == pytest.approx([0, -1.0, 0])


def test_units_and_quaternion_order():
    converted = Convention(quaternion="wxyz", units="mm").apply_track(track(), "world")
    pose = converted["pose"]
    assert pose["translation_mm"] == pytest.approx([1000.0, 2000.0, 3000.0])
    s = math.sin(math.pi / 4)
    assert pose["rotation_wxyz"] == pytest.approx([s, 0.0, 0.0, s])
    assert converted["velocity"]["linear_mmps"] == pytest.approx([100.0, 200.0, 0.0])


def test_covariance_scales_with_units_and_turns_with_the_frame():
    covariance = np.diag([1.0, 4.0, 9.0, 0.1, 0.2, 0.3]).tolist()
    converted = Convention(frame="ned", units="mm").apply_track(
        {**track(), "covariance": covariance}, "world"
    )
    assert np.diag(converted["covariance"]) == pytest.approx([4e6, 1e6, 9e6, 0.2, 0.1, 0.3])


def test_pose_sets_keep_camera_axes_and_say_their_convention():
    pose = {"camera": NORTH_FACING, "world": NORTH_FACING, "covariance": None}
    converted = Convention(frame="ned").apply({"poses": [pose]})
    assert converted["poses"][0]["camera"]["translation_m"] == [1.0, 2.0, 3.0]
    assert converted["poses"][0]["world"]["translation_m"] == pytest.approx([2.0, 1.0, -3.0])
    assert converted["convention"] == {"frame": "ned", "quaternion": "xyzw", "units": "m"}


# DeepSORT's world state (tracker/deepsort/spaces.py): x, y, yaw, z and their rates.
DEEPSORT_STATE = ("x", "y", "yaw", "z", "vx", "vy", "yaw_rate", "vz")


def deepsort_covariance() -> list[list[float]]:
    """A full symmetric 8x8 (every entry distinct), so a misplaced row or sign shows."""
    rng = np.random.default_rng(4)
    factor = rng.normal(size=(8, 8))
    return (factor @ factor.T).tolist()


def test_a_deepsort_covariance_turns_with_the_frame_entry_by_entry():
    sigma = np.asarray(deepsort_covariance())
    x, y, yaw, z, vx, vy, yaw_rate, vz = range(8)
    unity = np.asarray(
        Convention(frame="unity").apply_track({**track(), "covariance": sigma.tolist()}, "world")[
            "covariance"
        ]
    )
    # Unity x = -ROS y, y = ROS z, z = ROS x; a left turn (yaw up) is a negative turn about Unity's
    # y (left-handed): var and covariances pick the signs up.
    assert unity[x, x] == pytest.approx(sigma[y, y])
    assert unity[y, y] == pytest.approx(sigma[z, z])
    assert unity[z, z] == pytest.approx(sigma[x, x])
    assert unity[x, z] == pytest.approx(-sigma[y, x])
    assert unity[x, yaw] == pytest.approx(sigma[y, yaw])  # (-1)(-1)
    assert unity[y, yaw] == pytest.approx(-sigma[z, yaw])
    assert unity[vx, vz] == pytest.approx(-sigma[vy, vx])
    assert unity[yaw_rate, vy] == pytest.approx(-sigma[yaw_rate, vz])
    assert unity[yaw, yaw] == pytest.approx(sigma[yaw, yaw])
    ned = np.asarray(
        Convention(frame="ned").apply_track({**track(), "covariance": sigma.tolist()}, "world")[
            "covariance"
        ]
    )
    # NED: x = ENU y, y = ENU x, z = -ENU z; yaw about z down turns the other way.
    assert ned[x, y] == pytest.approx(sigma[y, x])
    assert ned[z, x] == pytest.approx(-sigma[z, y])
    assert ned[yaw, x] == pytest.approx(-sigma[yaw, y])
    assert ned[yaw, z] == pytest.approx(sigma[yaw, z])  # (-1)(-1)
    assert ned[vz, yaw_rate] == pytest.approx(sigma[vz, yaw_rate])


def test_millimetres_scale_lengths_not_angles():
    sigma = np.asarray(deepsort_covariance())
    mm = np.asarray(
        Convention(units="mm").apply_track({**track(), "covariance": sigma.tolist()}, "world")[
            "covariance"
        ]
    )
    lengths = [0, 1, 3, 4, 5, 7]
    angles = [2, 6]
    assert mm[np.ix_(lengths, lengths)] == pytest.approx(1e6 * sigma[np.ix_(lengths, lengths)])
    assert mm[np.ix_(lengths, angles)] == pytest.approx(1e3 * sigma[np.ix_(lengths, angles)])
    assert mm[np.ix_(angles, angles)] == pytest.approx(sigma[np.ix_(angles, angles)])


def test_image_sets_are_pixels_and_pass_unchanged():
    image_track = {
        "track_id": 4,
        "box_xyxy": [10.0, 20.0, 50.0, 80.0],
        "velocity": {"linear_mps": [3.0, -2.0, 0.0], "angular_radps": [0.0, 0.0, 0.0]},
        "covariance": deepsort_covariance(),
    }
    convention = Convention(frame="unity", quaternion="wxyz", units="mm")
    converted = convention.apply({"frame_id": "image", "tracks": [image_track]})
    assert converted["tracks"] == [image_track]
    assert converted["convention"] == {"frame": "unity", "quaternion": "wxyz", "units": "mm"}


def test_camera_frame_tracks_keep_the_camera_axes():
    camera_track = {**track(), "covariance": deepsort_covariance()}
    converted = Convention(frame="ned", units="mm").apply_track(camera_track, "camera")
    assert converted["pose"]["translation_mm"] == pytest.approx([1000.0, 2000.0, 3000.0])
    assert converted["velocity"]["linear_mmps"] == pytest.approx([100.0, 200.0, 0.0])
    assert converted["velocity"]["angular_radps"] == pytest.approx([0.0, 0.0, 1.0])
    sigma = np.asarray(camera_track["covariance"])
    assert np.asarray(converted["covariance"])[0, 0] == pytest.approx(1e6 * sigma[0, 0])
    assert np.asarray(converted["covariance"])[2, 2] == pytest.approx(sigma[2, 2])


@pytest.mark.parametrize(
    "covariance, shape",
    [
        (np.eye(5).tolist(), "5x5"),
        ([[1.0, 0.0], [0.0]], "2x1/2"),
        ([], "0x0"),
    ],
)
def test_a_covariance_of_unknown_layout_is_refused_with_the_known_ones(covariance, shape):
    with pytest.raises(UnconvertibleMessage) as refused:
        Convention(frame="unity").apply_track({**track(), "covariance": covariance}, "world")
    message = str(refused.value)
    assert message.startswith(f"track 1: a covariance of shape {shape} has no known layout")
    assert "8x8 (DeepSORT world state (x, y, yaw, z, vx, vy, yaw_rate, vz))" in message
    assert "6x6 (pose (tx, ty, tz, rx, ry, rz))" in message
    # The native convention serves it as published.
    assert Convention().apply_track({**track(), "covariance": covariance}, "world")[
        "covariance"
    ] == (covariance)
