"""The close-range pass (backends/close_range.py): a frame whose candidates span most of it is read
again shrunk inside the network input, and those candidates land on the same frame pixels; the
zoomed letterbox places the frame where its transform says; fine-tuning on arena renders starts
from the given weights; the `close` scene mix renders close cameras; crops of whole robots can be
thinned so that robots cut by the frame border weigh more."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from fleetsight.arena.settings import ArenaConfig
from fleetsight.common.errors import ConfigError
from fleetsight.detector.backends.base import Backend
from fleetsight.detector.backends.close_range import (
    moved_between_inputs,
    parts_of_close_robots,
    spans_frame,
)
from fleetsight.detector.backends.detector import Detector, DetectorParams
from fleetsight.detector.model_file import load_model_file
from fleetsight.detector.model_metadata import DEFAULT_WEIGHTS_PATH
from fleetsight.detector.network.decode import Candidates
from fleetsight.detector.network.letterbox import letterbox, letterbox_transform
from fleetsight.detector.train.loop import TrainConfig, Trainer
from fleetsight.detector.train.refiner_crops import frame_crops
from fleetsight.detector.train.scenes import RenderedFrame, random_arena_config
from fleetsight.robots.mirror import mirror_index
from fleetsight.robots.registry import load_registry

REGISTRY = load_registry()
K = 22


def _candidates(boxes: list[list[float]], score: float = 0.9) -> Candidates:
    boxes_xyxy = np.array(boxes, np.float32).reshape(-1, 4)
    m = len(boxes_xyxy)
    centres = (boxes_xyxy[:, :2] + boxes_xyxy[:, 2:]) / 2.0
    keypoints = np.concatenate(
        [np.repeat(centres[:, None], K, axis=1), np.full((m, K, 1), 0.9, np.float32)], axis=2
    )
    return Candidates(
        boxes_xyxy,
        np.full(m, score, np.float32),
        np.zeros(m, np.int64),
        keypoints,
        np.tile(np.eye(1, 64, dtype=np.float32), (m, 1)),
    )


class _ScriptedBackend(Backend):
    """The shipped weights' metadata; forward remembers its batches; decode returns, per call,
    the next scripted candidates (input px of that call's input)."""

    name = "scripted"

    def __init__(self, script: list[Candidates]) -> None:
        _, self.metadata = load_model_file(DEFAULT_WEIGHTS_PATH, REGISTRY)
        self.weights_path = DEFAULT_WEIGHTS_PATH
        self.script = list(script)
        self.batches: list[np.ndarray] = []

    def forward(self, batch: np.ndarray) -> np.ndarray:
        self.batches.append(batch)
        return np.zeros((batch.shape[0], 1, 1), np.float32)

    def decode(self, raw: np.ndarray, score_threshold: float) -> Candidates:
        return self.script.pop(0)


def test_the_zoomed_letterbox_centres_the_shrunk_frame_where_its_transform_says():
    image = np.full((480, 640, 3), 40, np.uint8)
    image[200:210, 500:510] = 250  # a bright square, centre (504.5, 204.5) in pixel centres
    boxed, transform = letterbox(image, 288, 384, zoom=0.5)
    assert transform.scale == pytest.approx(0.3)
    assert (transform.pad_x, transform.pad_y) == (96.0, 72.0)
    assert (boxed[:70] == 114).all() and (boxed[:, :94] == 114).all()  # grey around the frame
    grey = boxed.astype(float).sum(axis=2)
    bright = np.argwhere(grey > grey.max() * 0.5).mean(axis=0)[::-1]
    assert bright == pytest.approx(transform.to_input(np.array([504.5, 204.5])), abs=0.6)
    assert letterbox_transform(480, 640, 288, 384, zoom=1.0).scale == pytest.approx(0.6)


def test_candidates_move_between_inputs_onto_the_same_frame_points():
    first = letterbox_transform(480, 640, 288, 384)
    zoomed = letterbox_transform(480, 640, 288, 384, zoom=0.5)
    frame_box = np.array([100.0, 50.0, 400.0, 300.0])
    in_zoomed = zoomed.to_input(frame_box.reshape(2, 2)).reshape(1, 4)
    moved = moved_between_inputs(_candidates(in_zoomed.tolist()), zoomed, first)
    assert first.boxes_to_source(moved.boxes_xyxy)[0] == pytest.approx(frame_box, abs=1e-3)
    assert first.to_source(moved.keypoints[0, :, :2]) == pytest.approx(
        np.tile([250.0, 175.0], (K, 1)), abs=1e-3
    )


def test_only_a_candidate_spanning_most_of_the_frame_starts_the_close_range_pass():
    transform = letterbox_transform(480, 640, 288, 384)  # the frame is 384 x 288 input px
    assert not spans_frame(_candidates([[0, 0, 190, 140]]), transform, 0.5)
    assert spans_frame(_candidates([[0, 0, 200, 100]]), transform, 0.5)  # > half the width
    assert spans_frame(_candidates([[0, 0, 50, 150]]), transform, 0.5)  # > half the height
    assert not spans_frame(_candidates([]), transform, 0.5)


def test_a_close_robot_is_read_again_shrunk_and_its_box_published_in_frame_pixels():
    image = np.full((480, 640, 3), 60, np.uint8)
    first = letterbox_transform(480, 640, 288, 384)
    zoomed = letterbox_transform(480, 640, 288, 384, zoom=0.65)
    wide = [[10.0, 10.0, 370.0, 280.0]]  # the first pass: a box over most of the frame
    close_box = np.array([30.0, 20.0, 600.0, 470.0])  # the second pass's robot, frame px
    second = zoomed.to_input(close_box.reshape(2, 2)).reshape(1, 4).tolist()
    backend = _ScriptedBackend([_candidates(wide, 0.3), _candidates(second, 0.95)])
    params = DetectorParams(close_range_zoom=0.65, refined_duplicate_iou=1.0)
    detections = Detector(backend, params).detect([image])[0]
    assert len(backend.batches) == 2
    # The second forward saw the frame shrunk: grey rows above and below it.
    assert np.allclose(backend.batches[1][0, :, : int(zoomed.pad_y) - 1], 114 / 255)
    assert np.allclose(backend.batches[1][0, :, 144, 192], 60 / 255)  # the frame in the middle
    best = detections[0]
    assert best.score == pytest.approx(0.95)
    assert best.box_xyxy == pytest.approx(close_box.tolist(), abs=1e-3)
    assert first.scale == pytest.approx(0.6)


@pytest.mark.parametrize(
    "params", [DetectorParams(close_range_zoom=0.65), DetectorParams(close_range_zoom=None)]
)
def test_frames_without_a_close_robot_or_with_the_pass_off_take_one_forward(params):
    image = np.full((480, 640, 3), 60, np.uint8)
    small = _candidates([[10.0, 10.0, 100.0, 90.0]])
    wide = _candidates([[10.0, 10.0, 370.0, 280.0]])
    script = [small] if params.close_range_zoom is not None else [wide]
    backend = _ScriptedBackend(script)
    assert len(Detector(backend, params).detect([image])[0]) == 1
    assert len(backend.batches) == 1


def test_the_close_scene_mix_renders_close_cameras_and_keeps_the_usual_ones():
    rng = np.random.default_rng(0)
    heights = [
        ArenaConfig.model_validate(
            random_arena_config(rng, seed, REGISTRY.class_names, mix="close")
        ).camera.height_m
        for seed in range(200)
    ]
    close = np.array(heights) < 0.9
    assert 0.45 < close.mean() < 0.75 and min(heights) >= 0.4 and max(heights) <= 2.5
    with pytest.raises(ValueError, match="unknown scene mix"):
        random_arena_config(rng, 1, REGISTRY.class_names, mix="far")


def test_fine_tuning_on_renders_starts_from_the_given_weights(tmp_path):
    config = TrainConfig(out=tmp_path / "w.pt", steps=1, init_from=DEFAULT_WEIGHTS_PATH)
    trainer = Trainer(config)
    shipped, metadata = load_model_file(DEFAULT_WEIGHTS_PATH, REGISTRY)
    for name, tensor in shipped.state_dict().items():
        assert torch.equal(trainer.network.state_dict()[name], tensor), name
    trainer.step, trainer.elapsed_s = 5, 2.0
    record = trainer._record()
    assert (record.steps, record.wall_s) == (
        metadata.training.steps + 5,
        round(metadata.training.wall_s + 2.0, 1),
    )
    with pytest.raises(ConfigError, match="--size"):
        Trainer(
            TrainConfig(out=tmp_path / "w.pt", steps=1, size="large", init_from=config.init_from)
        )
    with pytest.raises(ConfigError, match="overwrite"):
        TrainConfig(out=DEFAULT_WEIGHTS_PATH, steps=1, init_from=DEFAULT_WEIGHTS_PATH).validate()


def _two_robot_frame() -> RenderedFrame:
    """One robot wholly in the image (22 keypoints in it), one cut by the border (6 in it)."""
    keypoints = np.zeros((2, K, 2), np.float32)
    keypoints[0] = [200.0, 200.0]
    keypoints[1] = [10.0, 300.0]
    visibility = np.full((2, K), 2, np.int8)
    visibility[1, 6:] = 0
    return RenderedFrame(
        np.full((480, 640, 3), 90, np.uint8),
        np.array([[150.0, 150.0, 260.0, 250.0], [0.0, 250.0, 60.0, 350.0]], np.float32),
        np.array([0, 1]),
        np.array([1, 2]),
        keypoints,
        visibility,
    )


def test_crops_of_whole_robots_can_be_thinned_and_cut_robots_are_always_kept():
    rng = np.random.default_rng(0)
    flips = mirror_index(REGISTRY)
    every = frame_crops(rng, _two_robot_frame(), 64, 1.25, flips, 0.0)
    assert sorted(c[3] for c in every) == [0, 1]
    only_cut = frame_crops(rng, _two_robot_frame(), 64, 1.25, flips, 0.0, keep_whole=0.0)
    assert [c[3] for c in only_cut] == [1]


def test_parts_of_a_close_robot_are_dropped_and_neighbours_kept():
    boxes = np.array(
        [
            [0.0, 0.0, 600.0, 470.0],  # a robot filling the 640 x 480 frame
            [100.0, 100.0, 300.0, 250.0],  # its wheel or arm, same class, inside it: a part
            [500.0, 300.0, 700.0, 480.0],  # same class, half outside it: a neighbour
            [50.0, 50.0, 150.0, 150.0],  # inside it but another class
            [200.0, 200.0, 250.0, 250.0],  # inside it but scoring higher than it
        ]
    )
    scores = np.array([0.6, 0.3, 0.3, 0.3, 0.7])
    classes = np.array([0, 0, 0, 1, 0])
    drop = parts_of_close_robots(boxes, scores, classes, (640, 480), 0.5, 0.9)
    assert drop.tolist() == [False, True, False, False, False]
    # Without a box spanning most of the frame nothing is a part (robots at a distance).
    far = boxes.copy()
    far[0] = [0.0, 0.0, 310.0, 230.0]
    assert not parts_of_close_robots(far, scores, classes, (640, 480), 0.5, 0.9).any()
