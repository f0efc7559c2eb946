"""Soft-NMS on hand-computed cases: A=[0,0,10,10], B=[5,0,15,10] overlap by IoU 50/150 = 1/3."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fleetsight.detector.softnms import SoftNmsParams, iou_one_to_many, soft_nms

A, B = [0.0, 0.0, 10.0, 10.0], [5.0, 0.0, 15.0, 10.0]
FAR = [100.0, 100.0, 110.0, 110.0]


@pytest.mark.parametrize(
    "box, others, expected",
    [
        (A, [B], [1 / 3]),
        (A, [A], [1.0]),
        (A, [FAR], [0.0]),
        (A, [[0.0, 0.0, 5.0, 5.0]], [0.25]),
    ],
)
def test_iou_table(box, others, expected):
    assert iou_one_to_many(np.array(box), np.array(others)) == pytest.approx(expected)


@pytest.mark.parametrize(
    "params, second_score",
    [
        (
            SoftNmsParams("gaussian", sigma=0.5, score_threshold=0.01),
            0.8 * math.exp(-(1 / 9) / 0.5),
        ),
        (
            SoftNmsParams("gaussian", sigma=0.1, score_threshold=0.01),
            0.8 * math.exp(-(1 / 9) / 0.1),
        ),
        (SoftNmsParams("linear", iou_threshold=0.3, score_threshold=0.01), 0.8 * (1 - 1 / 3)),
        (
            SoftNmsParams("linear", iou_threshold=0.5, score_threshold=0.01),
            0.8,
        ),  # under the threshold: untouched
        (SoftNmsParams("hard", iou_threshold=0.5, score_threshold=0.01), 0.8),
        (SoftNmsParams("hard", iou_threshold=0.3, score_threshold=0.01), None),  # suppressed
    ],
)
def test_two_overlapping_boxes(params, second_score):
    kept, scores = soft_nms(np.array([A, B]), np.array([0.9, 0.8]), np.array([0, 0]), params)
    if second_score is None:
        assert kept.tolist() == [0] and scores.tolist() == pytest.approx([0.9])
    else:
        assert kept.tolist() == [0, 1]
        assert scores.tolist() == pytest.approx([0.9, second_score])


def test_other_classes_are_not_decayed():
    kept, scores = soft_nms(
        np.array([A, B]),
        np.array([0.9, 0.8]),
        np.array([0, 1]),
        SoftNmsParams("hard", iou_threshold=0.1),
    )
    assert kept.tolist() == [0, 1] and scores.tolist() == pytest.approx([0.9, 0.8])


def test_decayed_below_threshold_is_discarded_and_order_follows_decayed_scores():
    # C duplicates A exactly: Gaussian decay exp(-1/0.5) = 0.135 -> 0.85 * 0.135 = 0.115 < 0.2.
    boxes = np.array([A, A, FAR])
    kept, scores = soft_nms(
        boxes,
        np.array([0.9, 0.85, 0.3]),
        np.zeros(3, int),
        SoftNmsParams("gaussian", sigma=0.5, score_threshold=0.2),
    )
    assert kept.tolist() == [0, 2] and scores.tolist() == pytest.approx([0.9, 0.3])


def test_decay_accumulates_over_rounds():
    # B is decayed by A, then (being under C) it is C's rival too: C=[10,0,20,10] overlaps B by 1/3,
    # A not at all.
    C = [10.0, 0.0, 20.0, 10.0]
    kept, scores = soft_nms(
        np.array([A, B, C]),
        np.array([0.9, 0.8, 0.85]),
        np.zeros(3, int),
        SoftNmsParams("gaussian", sigma=0.5, score_threshold=0.01),
    )
    decay = math.exp(-(1 / 9) / 0.5)
    assert kept.tolist() == [0, 2, 1]
    assert scores.tolist() == pytest.approx([0.9, 0.85, 0.8 * decay * decay])


def test_empty_and_below_threshold_inputs():
    assert soft_nms(np.zeros((0, 4)), np.zeros(0), np.zeros(0, int))[0].size == 0
    assert (
        soft_nms(
            np.array([A]), np.array([0.1]), np.array([0]), SoftNmsParams(score_threshold=0.25)
        )[0].size
        == 0
    )


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"method": "cubic"}, "unknown Soft-NMS method"),
        ({"sigma": 0.0}, "sigma"),
        ({"iou_threshold": 1.5}, "iou_threshold"),
    ],
)
def test_bad_parameters_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        SoftNmsParams(**kwargs)


def test_mismatched_lengths_are_refused():
    with pytest.raises(ValueError, match="differ in length"):
        soft_nms(np.array([A, B]), np.array([0.9]), np.array([0, 0]))
