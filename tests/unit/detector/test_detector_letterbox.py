"""Letterbox placement and the inverse mapping back to frame pixels."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from fleetsight.detector.network.letterbox import (
    PAD_VALUE,
    letterbox,
    letterbox_transform,
    to_network_batch,
)


@pytest.mark.parametrize(
    "source_hw, input_hw, scale, pad",
    [
        ((480, 640), (288, 384), 0.6, (0.0, 0.0)),  # 4:3 into 4:3: no padding
        ((480, 640), (256, 320), 0.5, (0.0, 8.0)),  # 240 rows placed in 256: 8 above, 8 below
        ((1080, 1920), (288, 384), 0.2, (0.0, 36.0)),  # 216 rows in 288
        ((640, 480), (288, 384), 0.45, (84.0, 0.0)),  # portrait: 216 columns in 384
        ((100, 100), (256, 320), 2.56, (32.0, 0.0)),  # upscaled
    ],
)
def test_transform_table(source_hw, input_hw, scale, pad):
    transform = letterbox_transform(*source_hw, *input_hw)
    assert transform.scale == pytest.approx(scale)
    assert (transform.pad_x, transform.pad_y) == pad


@pytest.mark.parametrize(
    "source_hw, input_hw",
    [((480, 640), (256, 320)), ((1080, 1920), (288, 384)), ((300, 200), (256, 320))],
)
def test_round_trip_and_image_placement(source_hw, input_hw):
    image = np.zeros((*source_hw, 3), np.uint8)
    image[...] = (10, 200, 30)
    boxed, transform = letterbox(image, *input_hw)
    assert boxed.shape == (*input_hw, 3)
    points = np.array([[0.0, 0.0], [source_hw[1], source_hw[0]], [17.5, 33.25]])
    assert transform.to_source(transform.to_input(points)) == pytest.approx(points, abs=1e-4)
    # The frame's corners land on the edges of the non-padded area; outside it is pad grey.
    x0, y0 = transform.to_input(np.array([0.0, 0.0]))
    x1, y1 = transform.to_input(np.array([source_hw[1], source_hw[0]]))
    inside = boxed[int(y0) + 1 : int(y1) - 1, int(x0) + 1 : int(x1) - 1]
    assert (inside == (10, 200, 30)).all()
    # Bilinear sampling blends the one pad row or column touching the frame; beyond it, pure grey.
    if y0 >= 2:
        assert (boxed[: int(y0) - 1] == PAD_VALUE).all()
    if x0 >= 2:
        assert (boxed[:, : int(x0) - 1] == PAD_VALUE).all()


def test_a_marked_pixel_maps_back_to_where_it_was():
    image = np.zeros((480, 640, 3), np.uint8)
    image[200:210, 300:310] = 255  # a 10-px white square centred on (304.5, 204.5)
    boxed, transform = letterbox(image, 256, 320)
    ys, xs = np.nonzero(boxed[..., 0] > 127)
    centre_in_input = np.array([(xs.min() + xs.max()) / 2 + 0.5, (ys.min() + ys.max()) / 2 + 0.5])
    # Pixel centres: input pixel edges (0..) map to frame edges, so compare square centres in edge
    # coordinates.
    assert transform.to_source(centre_in_input) == pytest.approx([305.0, 205.0], abs=1.0)


@pytest.mark.parametrize(
    "source_hw, input_hw, sigma",
    [
        ((480, 640), (256, 320), 6.0),
        ((480, 640), (288, 384), 6.0),
        ((1080, 1920), (288, 384), 15.0),
    ],
)
def test_a_blob_lands_where_the_transform_says_pixel_centres_at_integers(
    source_hw, input_hw, sigma
):
    """The convention training warps its frames with (x_in = x * scale + pad, pixel centres at
    integer coordinates): a smooth blob's centroid maps back onto its centre. (cv2.resize's
    convention, pixel edges at integers, would be 0.5 (1 - scale) input px off: 0.33 frame px at
    scale 0.6.)"""
    centre = np.array([300.3, 200.6])
    ys, xs = np.mgrid[: source_hw[0], : source_hw[1]]
    blob = np.exp(-((xs - centre[0]) ** 2 + (ys - centre[1]) ** 2) / (2 * sigma**2))
    image = np.repeat(np.round(PAD_VALUE + 140 * blob)[..., None], 3, axis=2).astype(np.uint8)
    boxed, transform = letterbox(image, *input_hw)
    weights = boxed[..., 0].astype(np.float64) - PAD_VALUE
    ys, xs = np.mgrid[: input_hw[0], : input_hw[1]]
    centroid = np.array([(weights * xs).sum(), (weights * ys).sum()]) / weights.sum()
    assert transform.to_source(centroid) == pytest.approx(centre, abs=0.03 / transform.scale)


def test_the_letterbox_is_the_training_warp():
    rng = np.random.default_rng(0)
    image = rng.integers(0, 256, (480, 640, 3), dtype=np.uint8)
    boxed, transform = letterbox(image, 256, 320)
    matrix = np.array(
        [[transform.scale, 0.0, transform.pad_x], [0.0, transform.scale, transform.pad_y]]
    )
    warped = cv2.warpAffine(
        image, matrix, (320, 256), flags=cv2.INTER_LINEAR, borderValue=(PAD_VALUE,) * 3
    )
    np.testing.assert_array_equal(boxed, warped)


def test_boxes_are_clipped_to_the_frame():
    transform = letterbox_transform(480, 640, 256, 320)
    boxes = transform.boxes_to_source(np.array([[-10.0, 0.0, 330.0, 300.0]]))
    assert boxes.tolist() == [[0.0, 0.0, 640.0, 480.0]]


def test_network_batch_is_rgb_float_nchw():
    image = np.zeros((32, 64, 3), np.uint8)
    image[..., 0] = 255  # blue in BGR
    batch = to_network_batch([image, image])
    assert batch.shape == (2, 3, 32, 64) and batch.dtype == np.float32
    assert batch[:, 2].max() == 1.0 and batch[:, 0].max() == 0.0


@pytest.mark.parametrize(
    "bad",
    [
        np.zeros((10, 10), np.uint8),
        np.zeros((10, 10, 3), np.float32),
        np.zeros((0, 10, 3), np.uint8),
        np.zeros((10, 10, 4), np.uint8),
    ],
)
def test_bad_images_are_refused(bad):
    with pytest.raises(ValueError, match="expected a non-empty"):
        letterbox(bad, 256, 320)
