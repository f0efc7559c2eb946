"""Labelled graphs from MOT17's training halves, built as the tracker builds them online.

Only frames <= seqLength // 2 of each sequence are read (the val halves and MOT15 are evaluation
data). The detections are det/det_noise.txt, the same noise model the benchmark runs on, each
matched to a ground-truth identity by IoU >= 0.5 (Hungarian; unmatched ones are false positives)
and kept from score 0.5 (the harness's min_score). A sample is one keyframe pair at a gap n drawn
from 1..10: the source nodes are what the tracker would hold at keyframe t0 (every detection of
t0, with the velocity from the same identity's previous keyframe observation, and the virtual
nodes: identities seen twice or more, last seen at an earlier keyframe within max_age_s), the
targets the detections of t1 = t0 + n; an edge is positive where both ends are one identity.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import linear_sum_assignment

from ...deepsort.spaces import box_iou
from ...evaluation.mot import MotSequence, read_sequences
from ..buffer import damped_velocity
from ..features import DetectionNodes, SourceNodes, camera_shift, prune, pseudo_depth
from ..network import EdgeGraph, edge_graph
from ..settings import GlomotSettings

MIN_SCORE = 0.5
MATCH_IOU = 0.5


@dataclass(frozen=True)
class Frame:
    """One frame's kept detections: box (N, 4) (cx, cy, w, h) px, identity (N,) (-1 false
    positive), depth (N,) pseudo-depth."""

    box: np.ndarray
    identity: np.ndarray
    depth: np.ndarray
    std: np.ndarray | None = None  # (N,) world poses' position std in object sizes; None: 0


@dataclass(frozen=True)
class TrainingSequence:
    name: str
    frame_rate: float
    frames: list[Frame]  # frames[f - 1] is frame f of the training half
    world: bool = False  # poses on the floor (arena_data.py), not image boxes


@dataclass(frozen=True)
class Graph:
    """One sample: its kept edges (network.EdgeGraph, numpy), label (E,) 1 where both ends are
    one identity, gap n."""

    edges: EdgeGraph
    label: np.ndarray
    gap: int


def load_training_halves(data: Path, settings: GlomotSettings) -> list[TrainingSequence]:
    """Every sequence under data, cut to its training half (frames <= seqLength // 2)."""
    return [_training_half(s, settings) for s in read_sequences(data, "det_noise")]


def _training_half(sequence: MotSequence, settings: GlomotSettings) -> TrainingSequence:
    half = sequence.length // 2
    gt = sequence.gt
    if sequence.has_class_labels:
        gt = gt[(gt[:, 6] == 1) & (gt[:, 7] == 1)]
    frames = []
    for frame in range(1, half + 1):
        rows = sequence.detections_in(frame)
        rows = rows[rows[:, 6] >= MIN_SCORE]
        truth = gt[gt[:, 0] == frame]
        box = np.column_stack(
            [rows[:, 2] + rows[:, 4] / 2, rows[:, 3] + rows[:, 5] / 2, rows[:, 4], rows[:, 5]]
        )
        identity = np.full(len(rows), -1, dtype=int)
        if len(rows) and len(truth):
            iou = box_iou(_xyxy(rows[:, 2:6]), _xyxy(truth[:, 2:6]))
            r, c = linear_sum_assignment(-iou)
            good = iou[r, c] >= MATCH_IOU
            identity[r[good]] = truth[c[good], 1].astype(int)
        depth = pseudo_depth(box, sequence.height, settings.pseudo_depth)
        frames.append(Frame(box, identity, depth))
    return TrainingSequence(sequence.name, sequence.frame_rate, frames)


def _xyxy(xywh: np.ndarray) -> np.ndarray:
    return np.hstack([xywh[:, :2], xywh[:, :2] + xywh[:, 2:]])


def sample_graph(
    sequence: TrainingSequence,
    rng: np.random.Generator,
    settings: GlomotSettings,
    max_gap: int = 10,
) -> Graph | None:
    """A random keyframe pair of the sequence at a random gap; None when it has no edge."""
    gap = int(rng.integers(1, max_gap + 1))
    history = int(np.ceil(settings.max_age_s * sequence.frame_rate / gap)) + 1
    count = len(sequence.frames)
    if count <= gap * 2:
        return None
    t1 = int(rng.integers(gap * 2 + 1, count + 1))
    keyframes = [t1 - gap * k for k in range(1, history + 2) if t1 - gap * k >= 1]
    sources = _sources(sequence, keyframes, t1, settings)
    if sources is None:
        return None
    nodes, identity = sources
    target = sequence.frames[t1 - 1]
    if not len(target.box):
        return None
    detections = DetectionNodes(
        target.box, target.depth, None, np.zeros(len(target.box), dtype=bool)
    )
    if settings.camera_motion and not sequence.world:
        fresh = nodes.dt_s == nodes.dt_s.min()  # the sources seen at t0
        nodes.shift = camera_shift(
            nodes.predicted_box(settings.motion_update)[fresh], detections.box
        )
    s = settings.pruning
    nm = settings.motion_update
    sigmas = settings.world.covariance_sigmas if sequence.world else 0.0
    mask = prune(nodes, detections, s.mode, s.max_distance, s.distance_per_second, s.k, nm, sigmas)
    if not mask.any():
        return None
    label = (identity[:, None] == target.identity[None, :]) & (identity[:, None] >= 0)
    edges = edge_graph(nodes, detections, mask, nm)
    return Graph(edges, label[edges.source, edges.detection].astype(np.float32), gap)


def _sources(
    sequence: TrainingSequence, keyframes: list[int], t1: int, settings: GlomotSettings
) -> tuple[SourceNodes, np.ndarray] | None:
    """The tracker's source nodes at t1 from the keyframes before it (newest first)."""
    t0 = keyframes[0]
    rate = sequence.frame_rate
    last: dict[int, tuple[int, np.ndarray, float, float]] = {}  # identity -> (frame, box,
    # depth, std)
    earlier: dict[int, list[tuple[int, np.ndarray]]] = {}  # the sightings before, newest first
    for frame in keyframes:  # newest first: the first sighting is the last observation
        observed = sequence.frames[frame - 1]
        for row, ident in enumerate(observed.identity.tolist()):
            if ident < 0:
                continue
            if ident not in last:
                last[ident] = (
                    frame,
                    observed.box[row],
                    float(observed.depth[row]),
                    _std(observed, row),
                )
            else:
                earlier.setdefault(ident, []).append((frame, observed.box[row]))
    baseline = settings.velocity_baseline_s * rate
    previous = {
        ident: next(((f, b) for f, b in seen if last[ident][0] - f >= baseline), seen[-1])
        for ident, seen in earlier.items()
    }
    rows: list[tuple[np.ndarray, int, float, np.ndarray, bool, int, float]] = []
    newest = sequence.frames[t0 - 1]
    for row, ident in enumerate(newest.identity.tolist()):
        if ident < 0:  # a false positive at t0: a tentative track of its own
            depth, std = float(newest.depth[row]), _std(newest, row)
            rows.append((newest.box[row], t0, depth, np.zeros(2), False, -1, std))
    for ident, (frame, box, depth, std) in last.items():
        pooled = frame != t0
        if pooled and (ident not in previous or (t1 - frame) / rate > settings.max_age_s):
            continue  # seen once and lost: a tentative track, dead; or too old for the pool
        velocity, moving = np.zeros(2), False
        if ident in previous:
            before, old_box = previous[ident]
            velocity, moving = (box[:2] - old_box[:2]) * rate / (frame - before), True
        rows.append((box, frame, depth, velocity, moving, ident, std))
    if not rows:
        return None
    boxes, frames, depths, velocities, has_velocity, identities, stds = zip(*rows, strict=True)
    dt_s = (t1 - np.array(frames, dtype=float)) / rate
    nodes = SourceNodes(
        box=np.array(boxes, dtype=float),
        velocity=damped_velocity(np.array(velocities), dt_s, settings.velocity_decay_s),
        has_velocity=np.array(has_velocity, dtype=bool),
        dt_s=dt_s,
        depth=np.array(depths, dtype=float),
        embedding=None,
        has_embedding=np.zeros(len(boxes), dtype=bool),
        std=np.array(stds, dtype=float),
    )
    return nodes, np.array(identities, dtype=int)


def _std(frame: Frame, row: int) -> float:
    return 0.0 if frame.std is None else float(frame.std[row])


def collate(graphs: list[Graph]) -> tuple[EdgeGraph, np.ndarray, np.ndarray]:
    """Graphs as one disjoint graph (indices offset), its labels (E,) and each edge's gap (E,)."""
    source_offsets = np.cumsum([0] + [g.edges.sources for g in graphs])
    detection_offsets = np.cumsum([0] + [g.edges.detections for g in graphs])
    edges = EdgeGraph(
        x=np.concatenate([g.edges.x for g in graphs]),
        context=np.concatenate([g.edges.context for g in graphs]),
        dt_s=np.concatenate([g.edges.dt_s for g in graphs]),
        source=np.concatenate(
            [g.edges.source + o for g, o in zip(graphs, source_offsets, strict=False)]
        ),
        detection=np.concatenate(
            [g.edges.detection + o for g, o in zip(graphs, detection_offsets, strict=False)]
        ),
        sources=int(source_offsets[-1]),
        detections=int(detection_offsets[-1]),
    )
    label = np.concatenate([g.label for g in graphs])
    gap = np.concatenate([np.full(len(g.label), g.gap, np.float32) for g in graphs])
    return edges, label, gap
