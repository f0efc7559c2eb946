"""The graph's inputs: node arrays, pseudo-depth, edge pruning and the edge features x_ij.

Boxes are (cx, cy, w, h) in pixels (image space); on the world floor a pose (x, y) becomes a box
(x, y, L, L) with L = object_size_m, so the same features read "box heights" as object sizes and
the size ratios and pseudo-depth are zero (there is no image to take them from).

x_ij = [f_app, f_pos, f_mo, f_pd] (FEATURES names every column):
- f_app: cosine distance of the embeddings and a presence flag (both 0 without embeddings);
- f_pos: foot-point (bottom centre) dx, dy from the source's last observation, in source box
  heights; log width and height ratios; dt in seconds since the source was last observed;
- f_mo: the detection's foot point against the source's predicted one (last observation plus
  velocity x dt), in source heights, its norm, and whether the source has a velocity;
- f_pd: D_j - D_i and |D_j - D_i| of the pseudo-depths D = 0.4 D_size + 0.2 D_pos + 0.4 D_occ.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

FEATURES: tuple[str, ...] = (
    "app_cos_distance",
    "app_present",
    "pos_foot_dx",
    "pos_foot_dy",
    "pos_log_w_ratio",
    "pos_log_h_ratio",
    "pos_dt_s",
    "mo_dx",
    "mo_dy",
    "mo_norm",
    "mo_has_velocity",
    "pd_diff",
    "pd_abs_diff",
)
GROUPS: dict[str, tuple[int, int]] = {"app": (0, 2), "pos": (2, 7), "mo": (7, 11), "pd": (11, 13)}
FEATURE_DIM = len(FEATURES)
CONTEXT_DIM = 3  # ACAM's context: normalised foot distance, appearance distance, appearance flag
_EPS = 1e-6
_CLIP = 10.0  # displacements beyond 10 heights carry no more information (and would dominate)


@dataclass
class SourceNodes:
    """S source nodes: tracks seen at the last keyframe and the buffer's virtual nodes.

    box (S, 4) last observed (cx, cy, w, h); velocity (S, 2) of the centre per second;
    has_velocity (S,) bool; dt_s (S,) seconds since last observed (> 0); depth (S,) pseudo-depth
    at that observation; embedding (S, E) unit rows or None; has_embedding (S,) bool; std (S,)
    position std of the last observation in box-height units (world poses; 0 in image space).
    """

    box: np.ndarray
    velocity: np.ndarray
    has_velocity: np.ndarray
    dt_s: np.ndarray
    depth: np.ndarray
    embedding: np.ndarray | None
    has_embedding: np.ndarray
    std: np.ndarray
    shift: np.ndarray | None = None  # (2,) the camera's motion this step, added to predictions

    def __len__(self) -> int:
        return len(self.box)

    def predicted_box(self, motion_update: bool = True) -> np.ndarray:
        """(S, 4): the centre advanced by velocity x dt (the node motion status update), and by
        the camera's shift where one was measured."""
        box = self.box.copy()
        if motion_update:
            box[:, :2] += self.velocity * self.dt_s[:, None] * self.has_velocity[:, None]
        if self.shift is not None:
            box[:, :2] += self.shift
        return box


@dataclass
class DetectionNodes:
    """D detections: box (D, 4) (cx, cy, w, h); depth (D,); embedding (D, E) or None."""

    box: np.ndarray
    depth: np.ndarray
    embedding: np.ndarray | None
    has_embedding: np.ndarray

    def __len__(self) -> int:
        return len(self.box)


def pseudo_depth(
    boxes: np.ndarray,
    image_height: float,
    weights: tuple[float, float, float] = (0.4, 0.2, 0.4),
) -> np.ndarray:
    """(N,) pseudo-depth of one frame's boxes (N, 4) (cx, cy, w, h) px; larger = nearer.

    D_size = (A - A_min) / (A_max - A_min + eps) over the frame; D_pos = 1 - (cy + h/2) / H of the
    foot point; D_occ = 1 / (1 + O), O the summed intersection with the others over own area.
    """
    boxes = np.asarray(boxes, dtype=float).reshape(-1, 4)
    if not len(boxes):
        return np.zeros(0)
    w_size, w_pos, w_occ = weights
    area = boxes[:, 2] * boxes[:, 3]
    d_size = (area - area.min()) / (area.max() - area.min() + _EPS)
    d_pos = 1.0 - (boxes[:, 1] + boxes[:, 3] / 2) / image_height
    corners = np.hstack([boxes[:, :2] - boxes[:, 2:] / 2, boxes[:, :2] + boxes[:, 2:] / 2])
    overlap_w = np.minimum(corners[:, None, 2], corners[None, :, 2]) - np.maximum(
        corners[:, None, 0], corners[None, :, 0]
    )
    overlap_h = np.minimum(corners[:, None, 3], corners[None, :, 3]) - np.maximum(
        corners[:, None, 1], corners[None, :, 1]
    )
    intersection = np.maximum(overlap_w, 0.0) * np.maximum(overlap_h, 0.0)
    np.fill_diagonal(intersection, 0.0)
    occlusion = intersection.sum(axis=1) / (area + _EPS)
    d_occ = 1.0 / (1.0 + occlusion)
    depth: np.ndarray = w_size * d_size + w_pos * d_pos + w_occ * d_occ
    return depth


def camera_shift(
    predicted: np.ndarray, detections: np.ndarray, max_offset: float = 0.5, min_matches: int = 3
) -> np.ndarray | None:
    """(2,) the frame's common motion: the median offset from predicted boxes (K, 4) of the
    sources seen at the last keyframe to their nearest detections (D, 4), pairs within max_offset
    source heights; None with fewer than min_matches such pairs (as DeepSORT's camera_shift)."""
    if min(len(predicted), len(detections)) < min_matches:
        return None
    offset = detections[None, :, :2] - predicted[:, None, :2]
    squared = (offset * offset).sum(axis=2)
    nearest = squared.argmin(axis=1)
    rows = np.arange(len(predicted))
    close = squared[rows, nearest] < (max_offset * predicted[:, 3]) ** 2
    if np.count_nonzero(close) < min_matches:
        return None
    shift: np.ndarray = np.median(offset[rows[close], nearest[close]], axis=0)
    return shift


def foot_points(boxes: np.ndarray) -> np.ndarray:
    """(N, 2) bottom centres of boxes (N, 4) (cx, cy, w, h)."""
    return np.stack([boxes[:, 0], boxes[:, 1] + boxes[:, 3] / 2], axis=1)


def prune(
    sources: SourceNodes,
    detections: DetectionNodes,
    mode: str,
    max_distance: float,
    distance_per_second: float,
    k: int,
    motion_update: bool = True,
    std_sigmas: float = 0.0,
) -> np.ndarray:
    """(S, D) bool: the edges kept. Distance: the centre distance from the source's predicted
    centre, in source heights, within max_distance + distance_per_second x dt (+ std_sigmas x
    std); kNN: j among i's k nearest and i among j's."""
    if not len(sources) or not len(detections):
        return np.zeros((len(sources), len(detections)), dtype=bool)
    predicted = sources.predicted_box(motion_update)
    offset = predicted[:, None, :2] - detections.box[None, :, :2]
    distance = np.sqrt((offset * offset).sum(axis=2)) / np.maximum(predicted[:, 3:4], _EPS)
    gate = max_distance + distance_per_second * sources.dt_s + std_sigmas * sources.std
    near = distance <= gate[:, None]
    if mode == "distance":
        return near
    mutual = _mutual_knn(distance, k)
    if mode == "knn":
        return mutual
    if mode == "both":
        return near & mutual
    return near | mutual


def _mutual_knn(distance: np.ndarray, k: int) -> np.ndarray:
    """(S, D) bool: pairs where each is among the other's k nearest (ties broken by index)."""
    s, d = distance.shape
    by_row = np.ones_like(distance, dtype=bool)
    by_column = np.ones_like(distance, dtype=bool)
    if d > k:
        by_row[:] = False
        rows = np.argpartition(distance, k - 1, axis=1)[:, :k]
        np.put_along_axis(by_row, rows, True, axis=1)
    if s > k:
        by_column[:] = False
        columns = np.argpartition(distance, k - 1, axis=0)[:k, :]
        np.put_along_axis(by_column, columns, True, axis=0)
    return by_row & by_column


def edge_features(
    sources: SourceNodes,
    detections: DetectionNodes,
    source_index: np.ndarray,
    detection_index: np.ndarray,
    motion_update: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """Features (E, FEATURE_DIM) float32 and ACAM contexts (E, CONTEXT_DIM) of the E edges
    source_index[e] -> detection_index[e]."""
    count = len(source_index)
    x = np.zeros((count, FEATURE_DIM), dtype=np.float32)
    context = np.zeros((count, CONTEXT_DIM), dtype=np.float32)
    if not count:
        return x, context
    i, j = source_index, detection_index
    box_i, box_j = sources.box[i], detections.box[j]
    heights = np.maximum(box_i[:, 3], _EPS)[:, None]
    both = sources.has_embedding[i] & detections.has_embedding[j]
    if sources.embedding is not None and detections.embedding is not None and both.any():
        cosine = 1.0 - np.einsum("ek,ek->e", sources.embedding[i], detections.embedding[j])
        x[:, 0] = np.where(both, cosine, 0.0)
        x[:, 1] = both
    foot_j = foot_points(box_j)
    delta = (foot_j - foot_points(box_i)) / heights
    x[:, 2:4] = np.clip(delta, -_CLIP, _CLIP)
    x[:, 4:6] = np.log(np.maximum(box_j[:, 2:4], _EPS) / np.maximum(box_i[:, 2:4], _EPS))
    x[:, 6] = sources.dt_s[i]
    predicted = foot_points(sources.predicted_box(motion_update)[i])
    residual = np.clip((foot_j - predicted) / heights, -_CLIP, _CLIP)
    x[:, 7:9] = residual
    x[:, 9] = np.sqrt((residual * residual).sum(axis=1))
    x[:, 10] = sources.has_velocity[i] & motion_update
    depth_diff = detections.depth[j] - sources.depth[i]
    x[:, 11] = depth_diff
    x[:, 12] = np.abs(depth_diff)
    context[:, 0] = np.minimum(np.sqrt((delta * delta).sum(axis=1)), _CLIP) / _CLIP
    context[:, 1] = x[:, 0]
    context[:, 2] = x[:, 1]
    return x, context
