"""The keypoint refiner: crops map frame pixels exactly, mirroring is label-preserving on the
registry's robots, targets and decoding agree, the loss can be minimised, weights files are checked,
and the Detector hands its boxes to the refiner."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from fleetsight.common.errors import ModelError
from fleetsight.detector.backends.detector import Detector, FrameDetections
from fleetsight.detector.backends.torch_backend import TorchBackend
from fleetsight.detector.refiner.crops import crop_window, cut_crop
from fleetsight.detector.refiner.metadata import refiner_metadata
from fleetsight.detector.refiner.model_file import load_refiner_file, save_refiner_file
from fleetsight.detector.refiner.network import RefinerNet
from fleetsight.detector.refiner.refine import KeypointRefiner, RefinedKeypoints, decode_heatmaps
from fleetsight.detector.refiner.spec import OUTPUT_STRIDE, RawRefinerOutput, RefinerSpec
from fleetsight.detector.train.refiner_crops import frame_crops, stack_crops
from fleetsight.detector.train.refiner_loss import RefinerLoss, gaussian_targets, keypoint_cells
from fleetsight.detector.train.scenes import RenderedFrame
from fleetsight.robots.mirror import mirror_index
from fleetsight.robots.registry import load_registry

REGISTRY = load_registry()
SPEC = RefinerSpec(
    num_classes=len(REGISTRY), num_keypoints=22, crop_size=64, channels=(8, 16, 16, 32)
)


def _bright_dot(shape: tuple[int, int], x: int, y: int) -> np.ndarray:
    image = np.zeros((*shape, 3), np.uint8)
    image[y - 1 : y + 2, x - 1 : x + 2] = 255
    return image


@pytest.mark.parametrize(
    "box",
    [
        (300.0, 200.0, 340.0, 230.0),  # enlarged: warpAffine path
        (100.0, 50.0, 600.0, 420.0),  # shrunk 4x: INTER_AREA path
        (-80.0, -60.0, 120.0, 100.0),
    ],
)  # off the frame's corner: padded
def test_crop_puts_a_frame_pixel_where_the_window_says(box):
    window = crop_window(np.array(box), 64)
    x, y = int((box[0] + box[2]) / 2 + 7), int((box[1] + box[3]) / 2 - 5)
    x, y = max(x, 2), max(y, 2)
    background = cut_crop(np.zeros((480, 640, 3), np.uint8), window, 64).astype(float)
    crop = (cut_crop(_bright_dot((480, 640), x, y), window, 64).astype(float) - background).sum(
        axis=2
    )
    rows, columns = np.mgrid[:64, :64]
    centroid = np.array([(crop * columns).sum(), (crop * rows).sum()]) / crop.sum()
    assert np.allclose(centroid, window.to_crop([x, y]), atol=0.35)
    assert np.allclose(window.to_frame(window.to_crop([x, y])), [x, y])


def test_crop_is_square_around_the_box_and_padded_grey():
    window = crop_window(np.array([0.0, 0.0, 40.0, 20.0]), 64, expand=1.25)
    assert window.scale == pytest.approx(64 / 50.0)
    assert np.allclose(window.to_crop([20.0, 10.0]), [32.0, 32.0])
    crop = cut_crop(np.zeros((480, 640, 3), np.uint8), window, 64)
    assert (crop[0, :] == 114).all() and (crop[-1, -1] == 0).all()


def _dotted_frame() -> RenderedFrame:
    keypoints = np.array([[200.0 + 4 * k, 150.0 + 3 * (k % 5)] for k in range(22)], np.float32)
    image = np.full((480, 640, 3), 40, np.uint8)
    image[
        int(keypoints[0, 1]) - 1 : int(keypoints[0, 1]) + 2,
        int(keypoints[0, 0]) - 1 : int(keypoints[0, 0]) + 2,
    ] = 255
    visibility = np.full(22, 2, np.int8)
    return RenderedFrame(
        image,
        np.array([[190.0, 140.0, 300.0, 170.0]], np.float32),
        np.array([0]),
        np.array([3]),
        keypoints[None],
        visibility[None],
    )


def test_training_crops_keep_keypoint_labels_on_their_pixels_even_mirrored():
    rng = np.random.default_rng(0)
    flips = mirror_index(REGISTRY)
    for _ in range(8):
        ((crop, keypoints, visibility, class_id),) = frame_crops(
            rng, _dotted_frame(), 64, 1.25, flips, 0.0
        )
        assert class_id == 0 and (visibility == 2).all()
        # Keypoint 0 is the bright dot; mirrored, the dot is labelled as keypoint 0's twin.
        grey = crop.astype(float).sum(axis=2)
        bright = np.array(np.unravel_index(grey.argmax(), grey.shape))[::-1]
        labelled_as = 0 if np.linalg.norm(keypoints[0] - bright) < 2.0 else flips[0][0]
        assert np.linalg.norm(keypoints[labelled_as] - bright) < 2.0


def test_targets_peak_at_the_keypoint_cell_and_offsets_are_sub_cell():
    keypoints = torch.tensor([[[10.0, 5.0], [63.9, 0.0]]])
    cells, offsets = keypoint_cells(keypoints, 16)
    assert cells.tolist() == [[[2, 1], [15, 0]]]
    assert torch.allclose(offsets, torch.tensor([[[0.5, 0.25], [0.975, 0.0]]]))
    targets = gaussian_targets(cells, 16)
    assert targets[0, 0, 1, 2] == 1.0 and targets[0, 0, 1, 3] == pytest.approx(np.exp(-0.5))


def test_decoding_a_hand_built_output_returns_peak_plus_offset():
    heatmaps = np.full((1, 2, 8, 8), -5.0)
    heatmaps[0, 0, 3, 6] = 2.0
    heatmaps[0, 1, 0, 1] = 0.0
    offsets = np.zeros((1, 2, 2, 8, 8))
    offsets[0, 0, :, 3, 6] = [0.25, 0.5]
    output = RawRefinerOutput(heatmaps, offsets, np.zeros((1, 3)), np.zeros((1, 2)))
    xy, confidence = decode_heatmaps(output, temperature=None)
    assert np.allclose(xy[0, 0], [(6 + 0.25) * OUTPUT_STRIDE, (3 + 0.5) * OUTPUT_STRIDE])
    assert np.allclose(xy[0, 1], [1 * OUTPUT_STRIDE, 0.0])
    assert np.allclose(confidence[0], [1 / (1 + np.exp(-2.0)), 0.5])
    # With the neighbourhood vote, cells 5 or more logits below the peak move it by < 0.05 px.
    assert np.allclose(decode_heatmaps(output)[0], xy, atol=0.05)


def test_the_peak_neighbours_vote_for_their_own_cell_plus_offset_weighted_by_their_logit():
    heatmaps = np.full((1, 1, 8, 8), -50.0)
    heatmaps[0, 0, 3, 6] = 2.0
    heatmaps[0, 0, 3, 7] = 2.0 - 0.5 * np.log(3.0)  # weight exp(-ln 3) = 1/3 at temperature 0.5
    heatmaps[0, 0, 5, 7] = 1.9  # outside the 3×3 neighbourhood: no vote
    offsets = np.zeros((1, 1, 2, 8, 8))
    offsets[0, 0, :, 3, 6] = [0.25, 0.5]
    offsets[0, 0, :, 3, 7] = [0.0, 0.5]
    xy, confidence = decode_heatmaps(
        RawRefinerOutput(heatmaps, offsets, np.zeros((1, 3)), np.zeros((1, 1))), 0.5
    )
    expected_column = (1.0 * 6.25 + (1 / 3) * 7.0) / (4 / 3)
    np.testing.assert_allclose(
        xy[0, 0], [expected_column * OUTPUT_STRIDE, 3.5 * OUTPUT_STRIDE], atol=1e-9
    )
    assert confidence[0, 0] == pytest.approx(1 / (1 + np.exp(-2.0)))
    # At the border the neighbourhood is cut, not wrapped: a peak in the corner stays in it.
    corner = np.full((1, 1, 8, 8), -50.0)
    corner[0, 0, 0, 0], corner[0, 0, 7, 7] = 3.0, 2.9
    xy, _ = decode_heatmaps(
        RawRefinerOutput(corner, np.zeros((1, 1, 2, 8, 8)), np.zeros((1, 3)), np.zeros((1, 1)))
    )
    np.testing.assert_allclose(xy[0, 0], [0.0, 0.0], atol=1e-9)


def test_the_refiner_loss_falls_on_one_batch():
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    samples = frame_crops(rng, _dotted_frame(), 64, 1.25, mirror_index(REGISTRY), 0.5) * 4
    batch = stack_crops(samples)
    network, loss = RefinerNet(SPEC), RefinerLoss()
    optimiser = torch.optim.AdamW(network.parameters(), lr=3e-3)
    history = []
    for _ in range(40):
        total, _ = loss(network(batch.crops), batch)
        optimiser.zero_grad()
        total.backward()
        optimiser.step()
        history.append(float(total.detach()))
    assert history[-1] < 0.5 * history[0]


@pytest.fixture(scope="module")
def refiner_file(tmp_path_factory):
    torch.manual_seed(1)
    path = tmp_path_factory.mktemp("refiner") / "refiner.pt"
    save_refiner_file(path, RefinerNet(SPEC).eval(), refiner_metadata(REGISTRY, SPEC))
    return path


def test_refiner_file_round_trip_and_refusals(refiner_file, tmp_path):
    _, metadata = load_refiner_file(refiner_file, REGISTRY)
    assert metadata.network == SPEC and metadata.class_names == REGISTRY.class_names
    with pytest.raises(ModelError, match="file not found"):
        load_refiner_file(tmp_path / "none.pt", REGISTRY)
    with pytest.raises(ModelError, match="format 'fleetsight.detector.keypointnet'"):
        from fleetsight.detector.model_metadata import DEFAULT_WEIGHTS_PATH

        load_refiner_file(DEFAULT_WEIGHTS_PATH, REGISTRY)
    archive = torch.load(refiner_file, weights_only=True)
    archive["metadata"]["class_names"] = ["a", "b", "c"]
    torch.save(archive, tmp_path / "renamed.pt")
    with pytest.raises(ModelError, match="trained for robot classes"):
        load_refiner_file(tmp_path / "renamed.pt", REGISTRY)


class _FixedReader:
    """A stand-in refiner runtime: every keypoint at crop pixel FIXED_CROP_XY, surely, class 2."""

    path = Path("fixed-reader")
    metadata = refiner_metadata(REGISTRY, SPEC)
    FIXED_CROP_XY = (38.0, 21.0)  # cell (9, 5) + offset (0.5, 0.25), times the stride 4

    def forward(self, crops: np.ndarray) -> RawRefinerOutput:
        batch, cells = len(crops), SPEC.heatmap_size
        heatmaps = np.full((batch, 22, cells, cells), -10.0)
        heatmaps[:, :, 5, 9] = 10.0
        offsets = np.zeros((batch, 22, 2, cells, cells))
        offsets[:, :, :, 5, 9] = [0.5, 0.25]
        class_logits = np.tile([0.0, 0.0, 10.0], (batch, 1))
        return RawRefinerOutput(heatmaps, offsets, class_logits, np.zeros((batch, 22)))


def test_the_detector_publishes_the_refiners_keypoints_and_class():
    from fleetsight.arena.scene import Arena

    image, _, _ = Arena.from_config({"seed": 3, "motion": {"robots": 4}}).render(0)
    refiner = KeypointRefiner(_FixedReader(), REGISTRY, flip_test=False)
    messages = Detector(TorchBackend(threads=1), refiner=refiner).detect([image])[0]
    assert messages, "the shipped detector found no robot to refine"
    for message in messages:
        # The crop is the box's centre, side 1.25 x its longer side, resampled to 64 px (SPEC).
        x1, y1, x2, y2 = message.box_xyxy
        side = 1.25 * max(x2 - x1, y2 - y1)
        origin = np.array([(x1 + x2 - side) / 2, (y1 + y2 - side) / 2])
        expected_xy = origin + np.array(_FixedReader.FIXED_CROP_XY) * side / 64
        keypoints = np.array(message.keypoints)
        assert keypoints.shape == (22, 3)
        np.testing.assert_allclose(keypoints[:, :2], np.tile(expected_xy, (22, 1)), atol=0.01)
        np.testing.assert_allclose(keypoints[:, 2], 1 / (1 + np.exp(-10.0)), rtol=1e-6)
        assert (message.class_id, message.class_name) == (2, REGISTRY.class_names[2])


def test_a_refiner_for_other_classes_is_refused(refiner_file):
    refiner = KeypointRefiner.from_file(refiner_file)
    refiner.metadata = refiner.metadata.model_copy(update={"class_names": ["x", "y", "z"]})
    with pytest.raises(ModelError, match="must match"):
        Detector(TorchBackend(threads=1), refiner=refiner)


def test_the_onnx_export_refines_like_torch(refiner_file, tmp_path):
    from fleetsight.detector.export_onnx import export_refiner_onnx

    difference = export_refiner_onnx(refiner_file, tmp_path / "refiner.onnx")
    assert difference < 1e-3
    image = np.random.default_rng(4).integers(0, 255, (480, 640, 3), dtype=np.uint8)
    boxes = np.array([[100.0, 80.0, 260.0, 200.0], [400.0, 300.0, 470.0, 350.0]])
    (torch_result,) = KeypointRefiner.from_file(refiner_file).refine([image], [boxes])
    (onnx_result,) = KeypointRefiner.from_file(tmp_path / "refiner.onnx", threads=1).refine(
        [image], [boxes]
    )
    assert np.allclose(torch_result.keypoints, onnx_result.keypoints, atol=1e-3)
    assert np.allclose(torch_result.class_probabilities, onnx_result.class_probabilities, atol=1e-4)


def test_crops_split_across_threads_read_as_in_one_run(refiner_file, tmp_path):
    from fleetsight.detector.export_onnx import export_refiner_onnx
    from fleetsight.detector.refiner.onnx_refiner import OnnxRefinerRuntime

    export_refiner_onnx(refiner_file, tmp_path / "refiner.onnx")
    crops = np.random.default_rng(5).random(
        (5, 3, SPEC.crop_size, SPEC.crop_size), dtype=np.float32
    )
    one = OnnxRefinerRuntime(tmp_path / "refiner.onnx", REGISTRY, threads=1).forward(crops)
    split_runtime = OnnxRefinerRuntime(tmp_path / "refiner.onnx", REGISTRY, threads=3)
    split = split_runtime.forward(crops)  # chunks of 2, 2 and 1 crops
    for name in ("heatmaps", "offsets", "class_logits", "visibility_logits"):
        np.testing.assert_allclose(getattr(split, name), getattr(one, name), atol=1e-5)
    single = split_runtime.forward(crops[3:4])  # one crop: the intra-op session
    np.testing.assert_allclose(single.heatmaps, one.heatmaps[3:4], atol=1e-5)


def test_a_foreign_onnx_file_is_not_taken_for_a_refiner(tmp_path, refiner_file):
    from fleetsight.detector.export_onnx import export_onnx

    detector_onnx = export_onnx(None, tmp_path / "detector.onnx").path
    with pytest.raises(ModelError, match="not a FleetSight refiner export"):
        KeypointRefiner.from_file(detector_onnx)


def test_the_onnx_backend_without_a_refiner_export_beside_it_says_how_to_make_one(tmp_path):
    from fleetsight.detector.backends.loading import RefinerOption, detector_for, load_backend
    from fleetsight.detector.export_onnx import export_onnx

    backend = load_backend(export_onnx(None, tmp_path / "detector.onnx").path, threads=1)
    with pytest.raises(
        ModelError,
        match=r"keypoint_refiner\.onnx: file not found; `fleetsight export detector --onnx`",
    ):
        detector_for(backend)
    assert detector_for(backend, refiner=RefinerOption(enabled=False)).refiner is None


def test_after_refinement_same_class_duplicates_are_one_robot():
    from fleetsight.detector.backends.detector import FrameDetections

    boxes = np.array(
        [[0, 0, 100, 60], [4, 2, 102, 62], [200, 0, 300, 60], [2, 0, 100, 61]], dtype=float
    )
    found = FrameDetections(
        boxes,
        np.array([0.9, 0.8, 0.7, 0.6]),
        np.array([1, 1, 1, 2]),
        np.zeros((4, 22, 3)),
        np.zeros((4, 64)),
    )
    merged = found.without_duplicates(0.7)
    # The second box repeats the first (same refined class); the fourth overlaps too but is another
    # class.
    assert merged.scores.tolist() == [0.9, 0.7, 0.6] and merged.class_ids.tolist() == [1, 1, 2]
    assert found.without_duplicates(1.0) is found


class _DotReader:
    """A stand-in refiner runtime that 'sees' keypoint 0 at the brightest crop pixel and says
    class 1."""

    path = Path("dot-reader")
    metadata = refiner_metadata(REGISTRY, SPEC)

    def forward(self, crops: np.ndarray) -> RawRefinerOutput:
        batch, _, size, _ = crops.shape
        cells = size // OUTPUT_STRIDE
        heatmaps = np.full((batch, 22, cells, cells), -10.0)
        offsets = np.zeros((batch, 22, 2, cells, cells))
        for b in range(batch):
            y, x = np.unravel_index(crops[b].sum(axis=0).argmax(), (size, size))
            column, row = x // OUTPUT_STRIDE, y // OUTPUT_STRIDE
            heatmaps[b, 0, row, column] = 10.0
            offsets[b, 0, :, row, column] = [x / OUTPUT_STRIDE - column, y / OUTPUT_STRIDE - row]
        class_logits = np.tile([0.0, 10.0, 0.0], (batch, 1))
        return RawRefinerOutput(heatmaps, offsets, class_logits, np.zeros((batch, 22)))


def test_the_flip_test_mirrors_the_second_reading_back_onto_the_right_keypoint():
    image = _bright_dot((240, 320), x=157, y=121) // 2
    image[121, 157] = 255  # one brightest pixel: the crop's argmax is unique, its mirror too
    box = np.array(
        [[140.0, 105.0, 180.0, 135.0]]
    )  # enlarged into the crop: 1 crop px = 0.78 frame px
    refiner = KeypointRefiner(_DotReader(), REGISTRY, flip_test=True)
    (refined,) = refiner.refine([image], [box])
    twin = mirror_index(REGISTRY)[1, 0]  # what keypoint 0 is called in the mirror image
    assert twin != 0
    # The direct reading puts keypoint 0 on the dot; the mirrored crop's keypoint 0 is the robot's
    # keypoint `twin`, and mirrored back it lands on the dot too.
    np.testing.assert_allclose(refined.keypoints[0, 0, :2], [157.0, 121.0], atol=0.5)
    # Equal up to the other reading's near-zero weight; a mapping off by one crop pixel is 0.78 px
    # away.
    np.testing.assert_allclose(
        refined.keypoints[0, twin, :2], refined.keypoints[0, 0, :2], atol=0.01
    )
    assert refined.keypoints[0, 0, 2] > 0.99 and refined.keypoints[0, twin, 2] > 0.99
    assert refined.class_probabilities[0].argmax() == 1
    plain = KeypointRefiner(_DotReader(), REGISTRY, flip_test=False)
    assert plain.refine([image], [box])[0].keypoints[0, twin, 2] < 0.01, (
        "without the flip test only keypoint 0 is seen"
    )


def test_keypoint_rescoring_ranks_by_keypoint_quality_and_drops_boxes_with_none_seen():
    boxes = np.array([[0, 0, 10, 10], [20, 0, 30, 10], [40, 0, 50, 10]], dtype=float)
    found = FrameDetections(
        boxes, np.array([0.9, 0.8, 0.7]), np.zeros(3, int), np.zeros((3, 22, 3)), np.zeros((3, 4))
    )
    keypoints = np.zeros((3, 22, 3))
    keypoints[0, :2, 2] = [0.5, 0.3]  # two seen: quality 0.4 -> 0.36
    keypoints[1, :3, 2] = [0.9, 0.9, 0.1]  # 0.1 is not seen: quality 0.9 -> 0.72
    keypoints[2, :, 2] = 0.15  # none seen: dropped
    refinement = RefinedKeypoints(keypoints, np.tile([0.1, 0.8, 0.1], (3, 1)))
    rescored = found.refined(refinement, rescore=True)
    np.testing.assert_allclose(rescored.scores, [0.72, 0.36])
    np.testing.assert_array_equal(rescored.boxes_xyxy, boxes[[1, 0]])
    assert rescored.class_ids.tolist() == [1, 1]
    plain = found.refined(refinement)
    np.testing.assert_allclose(plain.scores, [0.9, 0.8, 0.7])
