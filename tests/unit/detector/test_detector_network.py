"""Network shapes, assignment and losses on small hand-made cases."""

from __future__ import annotations

import pytest
import torch

from fleetsight.detector.network.layout import anchor_points
from fleetsight.detector.network.model import KeypointNet
from fleetsight.detector.network.spec import PRESETS, NetworkSpec
from fleetsight.detector.train.assign import TaskAlignedAssigner
from fleetsight.detector.train.geometry import complete_iou, pairwise_box_iou


@pytest.mark.parametrize("size", sorted(PRESETS))
@pytest.mark.parametrize("height, width", [(64, 96), (96, 64)])
def test_output_shape_matches_layout_and_anchors(size, height, width):
    spec = NetworkSpec(num_classes=3, num_keypoints=22, **PRESETS[size])
    network = KeypointNet(spec).eval()
    with torch.inference_mode():
        raw = network(torch.rand(2, 3, height, width))
    anchors, _ = anchor_points(height, width)
    assert raw.shape == (2, len(anchors), spec.layout.channels)


def test_untrained_class_scores_start_near_one_percent():
    network = KeypointNet(NetworkSpec(num_classes=3, num_keypoints=22)).eval()
    with torch.inference_mode():
        raw = network(torch.rand(1, 3, 64, 64))
    assert torch.sigmoid(raw[..., 4:7]).mean().item() == pytest.approx(0.01, abs=0.01)


def test_complete_iou_table():
    box = torch.tensor([[0.0, 0.0, 10.0, 10.0]])
    assert complete_iou(box, box).item() == pytest.approx(1.0, abs=1e-5)
    shifted = torch.tensor([[5.0, 0.0, 15.0, 10.0]])
    # IoU 1/3, centre distance 5² over enclosing diagonal 15² + 10², equal aspect ratios.
    assert complete_iou(shifted, box).item() == pytest.approx(1 / 3 - 25 / 325, abs=1e-5)


def test_pairwise_iou_shape_and_value():
    true = torch.tensor([[[0.0, 0.0, 10.0, 10.0]]])
    predicted = torch.tensor(
        [[[0.0, 0.0, 10.0, 10.0], [5.0, 0.0, 15.0, 10.0], [50.0, 50.0, 60.0, 60.0]]]
    )
    assert pairwise_box_iou(true, predicted)[0, 0].tolist() == pytest.approx(
        [1.0, 1 / 3, 0.0], abs=1e-6
    )


def test_assigner_takes_top_k_anchors_inside_the_box_only():
    anchors = torch.tensor([[x + 0.5, 4.0] for x in range(0, 40, 2)])  # 20 anchors on a row
    true_boxes = torch.tensor([[[0.0, 0.0, 15.0, 8.0]]])  # contains anchors at x < 15: 8 of them
    predicted = torch.tensor([[0.0, 0.0, 15.0, 8.0]]).expand(20, 4)[None].clone()
    scores = torch.full((1, 20, 2), 0.5)
    assignment = TaskAlignedAssigner(top_k=5).assign(
        scores, predicted, anchors, true_boxes, torch.tensor([[1]]), torch.tensor([[True]])
    )
    chosen = assignment.foreground[0].nonzero().flatten().tolist()
    assert len(chosen) == 5 and all(anchors[i, 0] < 15 for i in chosen)
    assert assignment.class_targets[0, chosen, 1].max().item() == pytest.approx(1.0, abs=1e-5)
    assert assignment.class_targets[0, :, 0].abs().sum().item() == 0.0


def test_an_anchor_claimed_by_two_robots_goes_to_the_one_it_overlaps_most():
    anchors = torch.tensor([[5.0, 5.0]])
    true_boxes = torch.tensor([[[0.0, 0.0, 10.0, 10.0], [0.0, 0.0, 30.0, 30.0]]])
    predicted = torch.tensor([[[0.0, 0.0, 11.0, 11.0]]])
    assignment = TaskAlignedAssigner().assign(
        torch.full((1, 1, 1), 0.5),
        predicted,
        anchors,
        true_boxes,
        torch.tensor([[0, 0]]),
        torch.tensor([[True, True]]),
    )
    assert assignment.foreground.tolist() == [[True]] and assignment.robot_index.tolist() == [[0]]
