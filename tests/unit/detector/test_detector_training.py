"""Training pieces: scene randomisation respects the seed split, augmentation keeps labels on the
pixels they label, the losses can be minimised, checkpoints resume."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from fleetsight.arena.seeds import SeedSplitError
from fleetsight.arena.settings import ArenaConfig
from fleetsight.detector.network.layout import anchor_points
from fleetsight.detector.network.model import KeypointNet
from fleetsight.detector.network.spec import NetworkSpec
from fleetsight.detector.train.batches import build_batch
from fleetsight.detector.train.loop import TrainConfig, Trainer
from fleetsight.detector.train.losses import DetectionLoss
from fleetsight.detector.train.scenes import RenderedFrame, random_arena_config
from fleetsight.robots.registry import load_registry

NAMES = load_registry().class_names


@pytest.mark.parametrize("seed", [0, 1, 9999])
def test_random_scenes_are_valid_arena_configs(seed):
    config = ArenaConfig.model_validate(
        random_arena_config(np.random.default_rng(seed), seed, NAMES)
    )
    assert 0.5 <= config.camera.height_m <= 2.5 and 1 <= config.motion.robots <= 15
    assert set(config.robot_types) <= set(NAMES)


@pytest.mark.parametrize("seed", [10_000, 12_345])
def test_evaluation_seeds_are_refused_for_training(seed):
    with pytest.raises(SeedSplitError):
        random_arena_config(np.random.default_rng(0), seed, NAMES)


def _dotted_frame() -> RenderedFrame:
    """A 480x640 dark frame, one robot: box (100, 100)-(300, 260), keypoints as bright dots."""
    image = np.full((480, 640, 3), 30, np.uint8)
    keypoints = np.array(
        [[120.0, 110.0], [280.0, 250.0], [200.0, 180.0]] + [[150.0, 150.0]] * 19, np.float32
    )
    for x, y in keypoints:
        image[int(y) - 2 : int(y) + 3, int(x) - 2 : int(x) + 3] = 255
    visibility = np.full(22, 2, np.int8)
    return RenderedFrame(
        image,
        np.array([[100.0, 100.0, 300.0, 260.0]], np.float32),
        np.array([1]),
        np.array([7]),
        keypoints[None],
        visibility[None],
    )


def test_without_augmentation_targets_are_the_letterboxed_truth():
    batch = build_batch(
        np.random.default_rng(0), [(0, _dotted_frame())], (288, 384), augment_strength=0.0
    )
    assert batch.boxes[0, 0].tolist() == pytest.approx([60.0, 60.0, 180.0, 156.0], abs=1e-4)
    assert batch.keypoints[0, 0, 0].tolist() == pytest.approx([72.0, 66.0], abs=1e-4)
    assert batch.instance[0, 0].item() == 7 and batch.classes[0, 0].item() == 1


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("crop_hw", [None, (192, 256)])
def test_augmented_keypoints_stay_on_their_pixels(seed, crop_hw):
    batch = build_batch(
        np.random.default_rng(seed),
        [(1, _dotted_frame())],
        (288, 384),
        augment_strength=1.0,
        crop_hw=crop_hw,
    )
    image = batch.images[0].mean(0).numpy()
    points, visibility = batch.keypoints[0, 0, :3].tolist(), batch.visibility[0, 0, :3].tolist()
    for (x, y), v in zip(points, visibility, strict=True):
        if v:
            assert image[int(y), int(x)] > 0.5, "an augmented keypoint no longer lies on its dot"
    assert batch.instance[0, 0].item() == 1007  # sequence slot 1, robot 7


def test_losses_fall_when_fitting_one_batch():
    torch.manual_seed(0)
    spec = NetworkSpec(num_classes=3, num_keypoints=22, width=0.25)
    network = KeypointNet(spec)
    anchors, strides = anchor_points(96, 128)
    loss = DetectionLoss(spec.layout, torch.from_numpy(anchors), torch.from_numpy(strides))
    frame = _dotted_frame()
    batch = build_batch(
        np.random.default_rng(0), [(0, frame), (0, frame)], (96, 128), augment_strength=0.0
    )
    optimiser = torch.optim.AdamW(network.parameters(), lr=5e-3)
    history = []
    for _ in range(12):
        total, terms = loss(network(batch.images), batch)
        optimiser.zero_grad()
        total.backward()
        optimiser.step()
        history.append(terms)
    for name in ("classes", "box", "pose", "keypoint_l1"):
        assert history[-1][name] < history[0][name], (name, [round(h[name], 3) for h in history])


def test_checkpoint_resumes_step_time_and_weights(tmp_path):
    config = TrainConfig(
        out=tmp_path / "w.pt",
        steps=10,
        input_height=64,
        input_width=96,
        crop_height=64,
        crop_width=96,
        checkpoint_dir=tmp_path / "ckpt",
    )
    first = Trainer(config)
    first.step, first.elapsed_s = 42, 12.5
    with torch.no_grad():
        next(first.network.parameters()).add_(1.0)
    first.save_checkpoint()
    resumed = Trainer(
        TrainConfig(
            out=tmp_path / "w.pt",
            steps=10,
            input_height=64,
            input_width=96,
            crop_height=64,
            crop_width=96,
            resume=tmp_path / "ckpt" / "last.pt",
        )
    )
    assert (resumed.step, resumed.elapsed_s) == (42, 12.5)
    assert torch.equal(next(resumed.network.parameters()), next(first.network.parameters()))
    assert resumed.export().is_file()
