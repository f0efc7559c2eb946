"""GLoMOT's tracks and the Dynamic Node Buffer Pool that caches the lost ones.

A track is a source node at the next keyframe while it was matched at this one; a confirmed track
left unmatched enters the pool with what it was last seen as (box or pose, embedding, velocity,
pseudo-depth, time). Each step the node motion status update advances every pooled node from its
last observation by its damped velocity (the straight line of a lost object grows less sure:
displacement v tau (1 - exp(-dt / tau)) rather than v dt); the pool's nodes rejoin the graph as
virtual nodes, and one that matches leaves the pool with its ID. A node older than max_age_s
leaves for good.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .features import SourceNodes


@dataclass(eq=False)  # identity: two tracks are never equal because they look alike
class GlomotTrack:
    """One object: box (4,) (cx, cy, w, h) last observed (world: x, y, L, L); velocity (2,) of
    the centre per second; time_s when last observed; std its position std in box heights."""

    track_id: int
    class_id: int
    class_name: str
    box: np.ndarray
    time_s: float
    depth: float
    embedding: np.ndarray | None = None
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(2))
    has_velocity: bool = False
    confirmed: bool = False
    hits: int = 1
    age: int = 1
    time_since_update: int = 0
    std: float = 0.0
    box_xyxy: np.ndarray | None = None
    yaw: float = 0.0
    z: float = 0.0
    history: list[tuple[float, np.ndarray]] = field(default_factory=list, repr=False)
    """Earlier observations (time_s, centre (2,)), oldest first: the velocity's baseline."""
    smoothed: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)
    """Image space, reported_box "smoothed": the box filter's mean (8,) and covariance (8, 8)."""

    @property
    def in_pool(self) -> bool:
        """A confirmed track missed at the last keyframe: a virtual node of the buffer pool."""
        return self.time_since_update > 0


def damped_velocity(velocity: np.ndarray, dt_s: np.ndarray, tau_s: float) -> np.ndarray:
    """(N, 2) the constant velocity that covers, in dt_s (N,), what velocity (N, 2) damped with
    time constant tau_s covers: v tau (1 - exp(-dt / tau)) / dt."""
    dt = np.maximum(dt_s, 1e-9)
    factor = tau_s * (1.0 - np.exp(-dt / tau_s)) / dt
    damped: np.ndarray = velocity * factor[:, None]
    return damped


class NodeBufferPool:
    """The lost tracks of one stream; the live ones are held beside it by the tracker."""

    def __init__(self, max_age_s: float) -> None:
        self.max_age_s = max_age_s
        self.nodes: list[GlomotTrack] = []

    def __len__(self) -> int:
        return len(self.nodes)

    def cache(self, track: GlomotTrack) -> None:
        self.nodes.append(track)

    def expire(self, now_s: float) -> list[GlomotTrack]:
        """Remove and return the nodes last seen more than max_age_s before now_s."""
        gone = [n for n in self.nodes if now_s - n.time_s > self.max_age_s]
        self.nodes = [n for n in self.nodes if now_s - n.time_s <= self.max_age_s]
        return gone

    def release(self, track: GlomotTrack) -> None:
        """A node matched again: it leaves the pool (its ID is the track's own)."""
        self.nodes = [n for n in self.nodes if n is not track]

    def holds(self, track: GlomotTrack) -> bool:
        return any(n is track for n in self.nodes)


def source_nodes(
    tracks: list[GlomotTrack], now_s: float, tau_s: float, embedding_dim: int | None
) -> SourceNodes:
    """The graph's source nodes for the keyframe at now_s: each track as last seen, with the
    velocity the motion status update moves it by."""
    count = len(tracks)
    box = np.array([t.box for t in tracks], dtype=float).reshape(count, 4)
    dt_s = np.array([max(now_s - t.time_s, 1e-6) for t in tracks], dtype=float)
    velocity = np.array([t.velocity for t in tracks], dtype=float).reshape(count, 2)
    has_embedding = np.array([t.embedding is not None for t in tracks], dtype=bool)
    embedding = None
    if embedding_dim is not None and has_embedding.any():
        embedding = np.zeros((count, embedding_dim))
        for row, track in enumerate(tracks):
            if track.embedding is not None and len(track.embedding) == embedding_dim:
                embedding[row] = track.embedding
            else:
                has_embedding[row] = False
    return SourceNodes(
        box=box,
        velocity=damped_velocity(velocity, dt_s, tau_s),
        has_velocity=np.array([t.has_velocity for t in tracks], dtype=bool),
        dt_s=dt_s,
        depth=np.array([t.depth for t in tracks], dtype=float),
        embedding=embedding,
        has_embedding=has_embedding,
        std=np.array([t.std for t in tracks], dtype=float),
    )
