"""Which track becomes a detection's PnP-FT prior: the fresh confirmed track of the detection's
class whose floor point projects inside its box, nearest the box centre (service.py)."""

import numpy as np

from fleetsight.common.calibration import CameraCalibration
from fleetsight.common.geometry import rotation_from_quaternion
from fleetsight.common.projection import pixels_to_plane
from fleetsight.common.simple_robot import SimpleRobotModel
from fleetsight.pose.service import PoseService, _prior
from fleetsight.pose.settings import PoseSettings
from fleetsight.proto.messages import Detection, Track, TrackSet, Transform

CALIBRATION = CameraCalibration()
BOX = [200.0, 150.0, 300.0, 250.0]  # centre (250, 200)


def _track(track_id: int, pixel: tuple[float, float], **changes: object) -> Track:
    """A track whose floor point (world z = 0) projects at ``pixel``."""
    floor = pixels_to_plane(CALIBRATION, np.array([pixel]), 0.0)[0]
    fields: dict[str, object] = {
        "track_id": track_id,
        "class_id": 0,
        "class_name": "diff_small",
        "state": "confirmed",
        "pose": Transform(translation_m=floor.tolist(), rotation_xyzw=[0.0, 0.0, 0.0, 1.0]),
        "age": 5,
        "hits": 5,
        "time_since_update": 0,
    }
    return Track(**{**fields, **changes})


def _service(tracks: list[Track], frame_id: str = "world") -> PoseService:
    service = PoseService(None, PoseSettings(), {"cam0": CALIBRATION}, SimpleRobotModel())
    message = TrackSet(
        camera_id="cam0", seq=1, capture_ns=1, tracker="t", frame_id=frame_id, tracks=tracks
    )
    service._cameras.use("cam0", lambda: None)
    service._cameras.put("cam0", message)
    return service


def _chosen(service: PoseService, class_id: int = 0) -> np.ndarray | None:
    detection = Detection(class_id=class_id, class_name="diff_small", score=0.9, box_xyxy=BOX)
    candidates = service._prior_candidates("cam0", CALIBRATION)
    assert candidates is not None
    return _prior(detection, candidates)


def test_the_nearest_fresh_confirmed_track_of_the_class_inside_the_box_is_the_prior():
    nearest = _track(6, (255.0, 204.0))
    tracks = [
        _track(1, (250.0, 200.0), class_id=1),  # another class, at the very centre
        _track(2, (251.0, 200.0), state="tentative"),
        _track(3, (249.0, 201.0), time_since_update=2),  # missed two frames: stale
        _track(4, (320.0, 200.0)),  # outside the box, though near
        _track(5, (210.0, 160.0)),  # inside, farther than track 6
        nearest,
        _track(7, (250.0, 200.0), pose=None),
    ]
    chosen = _chosen(_service(tracks))
    assert chosen is not None
    assert nearest.pose is not None
    np.testing.assert_allclose(chosen[:3, 3], nearest.pose.translation_m)
    np.testing.assert_allclose(chosen[:3, :3], rotation_from_quaternion([0.0, 0.0, 0.0, 1.0]))


def test_no_prior_without_a_qualifying_track():
    assert _chosen(_service([_track(1, (320.0, 200.0))])) is None
    assert _chosen(_service([_track(1, (250.0, 200.0))]), class_id=2) is None
    assert _chosen(_service([])) is None


def test_no_candidates_from_tracks_outside_the_world_frame_or_without_tracks():
    camera_frame = _service([_track(1, (250.0, 200.0))], frame_id="camera")
    assert camera_frame._prior_candidates("cam0", CALIBRATION) is None
    assert _service([])._prior_candidates("cam1", CALIBRATION) is None
