"""Configuration of GLoMOT; docs/tracker.md ("GLoMOT") explains every default."""

from __future__ import annotations

from typing import Final, Literal

from pydantic import Field

from fleetsight.common.settings import StrictModel

NAME: Final = "glomot"


class PruningSettings(StrictModel):
    """Which source-detection edges the graph keeps (the paper's pre-pruned graph G'_t)."""

    mode: Literal["distance", "knn", "both", "either"] = Field(
        "both",
        description="distance: centre distance within the gate; knn: mutual k nearest "
        "neighbours; both: both tests; either: one of them",
    )
    max_distance: float = Field(
        3.0,
        gt=0,
        description="image: largest centre distance in source box heights (from the source's "
        "predicted centre); world: in units of object_size_m",
    )
    distance_per_second: float = Field(
        2.0,
        ge=0,
        description="the gate grows by this many heights per second since the source was last "
        "seen (a lost object may have walked further)",
    )
    k: int = Field(5, ge=1, description="mutual kNN: each side's k nearest")


class WorldFeatureSettings(StrictModel):
    """World floor: poses in metres stand in for boxes."""

    # 3 m, not a robot's 0.36 m: the network learnt its scale from pedestrians' boxes in MOT17;
    # normalised by a robot's size, a robot's 1.5 m/s reads as 5 heights a second, far outside
    # what it saw. Chosen with match_threshold on the crowded arena's tuning seeds (1, 2; IDF1 at
    # n = 10: 0.3 m 40.4, 1 m 50.6, 2 m 61.4, 3 m 70.1, 4 m 71.0, 5 m 68.9; docs/glomot.md).
    object_size_m: float = Field(
        3.0,
        gt=0,
        description="the length that plays a box height's part (normalises floor displacements)",
    )
    covariance_sigmas: float = Field(
        3.0, ge=0, description="the pruning gate widens by this many pose std (from covariance)"
    )
    match_threshold: float = Field(
        0.2,
        gt=0,
        lt=1,
        description="on the floor, edges scored below this are never matched (the image-space "
        "match_threshold's part; floor edges score lower)",
    )
    # Chosen on the default arena's tuning seeds 1 and 2 (300 frames, IDF1 at n = 1 / 10):
    # 0.6 (the image-space value) 99.3 / 99.3, 0.5 99.3 / 99.3, 0.4 99.6 / 99.3, 0.3 100.0 / 99.8,
    # 0.25 99.0 / 99.8 (a false pose starts a track); pose scores are lower than MOT17's boxes: a
    # robot seen at 0.26-0.57 for its first 40 frames was never started at 0.6 (docs/glomot.md).
    new_track_min_score: float = Field(
        0.3,
        ge=0,
        le=1,
        description="on the floor, an unmatched pose starts a track at this score or more (the "
        "image-space new_track_min_score's part)",
    )
    heading_gate_deg: float | None = Field(
        90.0,
        gt=0,
        le=180,
        description="an edge whose source and pose headings differ by more is pruned (the pose's "
        "yaw where it is reliable: not flagged unreliable); None: no heading gate. Chosen on the "
        "crowded arena's tuning seeds (IDF1 at n = 10, the gate applied to the scores: 60 / 90 / "
        "120 / none 69.1 / 73.5 / 72.3 / 70.1; as built, pruning before the network, 90: 75.0)",
    )


class GlomotSettings(StrictModel):
    type: Literal["glomot"] = NAME
    state_space: Literal["image", "world"] = Field(
        "image", description="image: boxes in pixels; world: poses on the floor in metres"
    )
    weights: str | None = Field(
        None, description="SMPNet weights (.npz with its metadata); None: the shipped file"
    )
    match_threshold: float = Field(
        0.35, gt=0, lt=1, description="edges scored below this are never matched"
    )
    new_track_min_score: float = Field(
        0.6, ge=0, le=1, description="an unmatched detection starts a track at this score or more"
    )
    n_init: int = Field(1, ge=1, description="hits before a new track is confirmed")
    max_age_s: float = Field(
        3.0, gt=0, description="seconds a lost track waits in the buffer pool before it leaves"
    )
    velocity_decay_s: float = Field(
        2.0,
        gt=0,
        description="the node motion status update damps a buffered node's velocity with this "
        "time constant (a lost object's straight line grows less sure)",
    )
    velocity_baseline_s: float = Field(
        0.3,
        ge=0,
        description="a track's velocity spans its last observation and the newest earlier one at "
        "least this long before (the oldest kept if none is); 0: the last two observations",
    )
    embedding_momentum: float = Field(
        0.9, ge=0, lt=1, description="a track's embedding: this much old, the rest new"
    )
    pseudo_depth: tuple[float, float, float] = Field(
        (0.4, 0.2, 0.4), description="weights (size, position, occlusion) of the pseudo-depth"
    )
    motion_update: bool = Field(
        True, description="NM: advance buffered nodes by their velocity (off: they stand still)"
    )
    reported_box: Literal["smoothed", "detection"] = Field(
        "smoothed",
        description="image space: the box a track reports; smoothed: its detections through a "
        "constant-velocity Kalman filter (DeepSORT's image-space noise), detection: the last one",
    )
    smoothing_max_gap_s: float = Field(
        0.1,
        ge=0,
        description="reported_box smoothed: a track's filter restarts at its detection when "
        "it was last updated longer ago than this (at low frame rates the box is reported as "
        "detected)",
    )
    camera_motion: bool = Field(
        False,
        description="image space: add the frame's common motion (the median offset from the "
        "tracks seen at the last keyframe to their nearest detections) to every prediction",
    )
    pruning: PruningSettings = Field(default_factory=PruningSettings)
    world: WorldFeatureSettings = Field(default_factory=WorldFeatureSettings)
    max_frame_interval_s: float = Field(
        5.0, gt=0, description="longest time step taken in one go; longer gaps are clamped"
    )
    known_class_ids: list[int] | None = Field(
        None, description="class ids accepted; None accepts any non-negative id"
    )
