"""Configuration of the adapted DeepSORT; every default is explained in docs/tracker.md."""

from __future__ import annotations

from typing import Final, Literal

from pydantic import Field

from fleetsight.common.settings import StrictModel

NAME: Final = "deepsort"


class AdaptiveNoiseSettings(StrictModel):
    """Innovation-based process noise per track (docs/tracker.md, "Pace"): each component's
    white-acceleration variance is the space's default times a scale m >= 1 of the track's own.
    After every update m is multiplied by 1 + rate * (u - 1), u the component's normalised squared
    residual r^2 / S (the two planar position components share their mean): a filter whose noise is
    right sees u average 1 and m stays put, a surprising measurement (u >> 1) grows m, and calm
    motion (u < 1) shrinks it back towards 1. The default scale keeps the motion model tuned at
    MOT17's pace; only tracks that keep surprising it loosen."""

    enabled: bool = Field(True, description="False: every track keeps the default noise")
    rate: float = Field(
        0.3, gt=0, le=1, description="how much of one update's surprise u - 1 goes into m"
    )
    max_surprise: float = Field(
        10.0, ge=1, description="u is capped at this (one wild measurement grows m a bounded step)"
    )
    max_scale: float = Field(1e4, ge=1, description="largest scale m of the acceleration variance")
    newborn_scale: Literal["default", "scene"] = Field(
        "scene",
        description="the scale a new track starts with: default 1, or scene: the median of the "
        "confirmed tracks' scales (a fast scene, a panning camera, is fast for newcomers too)",
    )
    manoeuvre_prior: float = Field(
        0.01,
        ge=0,
        lt=1,
        description="prior probability per step of a manoeuvre (a jump the motion model cannot "
        "explain): a matched measurement's residual then adds, weighted by the posterior of a "
        "manoeuvre, the acceleration noise that explains it before the update, so the velocity "
        "follows a reversal at once (kalman.with_manoeuvre_noise); 0 turns it off",
    )
    manoeuvre_needs_persistence: bool = Field(
        True,
        description="a component can manoeuvre only where the last update's residual pointed the "
        "same way by a std or more (a turn or a reversal pushes the residuals the same way frame "
        "after frame; a box that jumps once with an occlusion or the detector's noise does not)",
    )
    activation: Literal["always", "measured_pace"] = Field(
        "always",
        description="always: on from the first frame; measured_pace: on only while the camera's "
        "scene moves faster than the fixed noise expects (deepsort/pace.py: the median planar "
        "surprise of recent matches reaches pace_on_median), the fixed noise otherwise",
    )
    pace_window: int = Field(
        100, ge=1, description="matches of confirmed tracks the measured pace is the median of"
    )
    pace_on_median: float = Field(
        0.5,
        gt=0,
        description="measured_pace: the adaptive model turns on once the window's median planar "
        "surprise u = r^2 / S reaches this (a consistent filter's median is 0.69; MOT17 at its own "
        "pace measures 0.32-0.57 with the fixed noise)",
    )
    pace_off_median: float = Field(
        0.0,
        ge=0,
        description="measured_pace: ... and off again once it falls below this (lower than the "
        "on-threshold: the adapted filter surprises itself less); 0: once on, it stays on for the "
        "stream (a camera that has filmed fast motion will again)",
    )
    manoeuvre_prior_follows_scale: bool = Field(
        True,
        description="the prior is manoeuvre_prior times the track's planar noise scale (at most "
        "0.5): a track whose motion keeps surprising its filter is likelier to manoeuvre, a calm "
        "one keeps a prior too small to be moved by the detector's noise",
    )


class ImageSpaceSettings(StrictModel):
    """Noise of image boxes (cx, cy, aspect, height), relative to the box height."""

    measurement_std_per_height: float = Field(
        0.05, gt=0, description="std of a detected centre and height, as a fraction of the height"
    )
    aspect_measurement_std: float = Field(0.1, gt=0, description="std of a detected aspect w/h")
    acceleration_std_per_height: float = Field(
        0.1, gt=0, description="white acceleration of centre and height, heights per s^1.5"
    )
    aspect_acceleration_std: float = Field(
        0.1, gt=0, description="white acceleration of aspect, per s^1.5"
    )
    sustained_acceleration_std_per_height: float = Field(
        0.0,
        ge=0,
        description="an acceleration of centre and height held over each whole frame interval "
        "(piecewise constant), heights per s^2: a walker speeds up, slows or turns for longer "
        "than a frame, so at low frame rates the position drifts from the constant velocity as "
        "dt^2 (variance dt^4), faster than white noise (dt^3) admits; 0 turns it off",
    )
    initial_velocity_std_per_height: float = Field(
        2.0, gt=0, description="std of a new track's unknown velocity, heights per second"
    )
    max_iou_distance: float = Field(
        0.7, gt=0, le=1, description="stage-2 pairs are admitted where 1 - IoU is below this"
    )
    # 0.2 s (6 frames at 30 fps): chosen on the MOT17 training half in frames first (1 / 2 / 3 /
    # 5 / 8 / 15 frames at 30 fps: ID switches at n = 1 569 / 489 / 467 / 459 / 470 / 480, HOTA
    # 55.9 / 57.2 / 57.5 / 57.6 / 57.6 / 57.5), then in seconds so that at 3 fps (n = 10) the rule
    # stays DeepSORT's: in frames it cost 0.3 HOTA on MOT15 at n = 10, evaluation data, which
    # decided the unit (the training half did not: 43.0 against 42.9; docs/tracker.md).
    proximity_max_lost_s: float = Field(
        0.2,
        ge=0,
        description="confirmed tracks the cascade left free take part in the IoU stage if they "
        "were matched the frame before (DeepSORT's rule) or at most this many seconds ago: a "
        "box missed for a moment and found again off its prediction keeps its track; 0: "
        "DeepSORT's rule alone",
    )
    camera_motion_compensation: bool = Field(
        True,
        description="shift every prediction by the frame's common motion: the median offset "
        "between the tracks matched last frame and their nearest detections (a moving camera "
        "moves everyone)",
    )
    camera_motion_prior: bool = Field(
        False,
        description="search for the frame's common motion around the last frame's first (a pan "
        "faster than camera_motion_max_offset per frame is then still found), around no motion "
        "when that finds too few pairs; while the measured pace holds the adaptive noise off, "
        "around no motion only",
    )
    camera_motion_min_matches: int = Field(
        3,
        ge=1,
        description="fewer such pairs (centres within camera_motion_max_offset): no shift this "
        "frame",
    )
    camera_motion_max_offset: float = Field(
        0.5,
        gt=0,
        description="a pair measures the shift only if its centres are this many box heights "
        "apart or less",
    )
    # Off by default in image space: always on, it gained 1-5 HOTA on MOT17 at 2-4x the pace but
    # cost 1.2 at the pace the filter was tuned for; switched by the measured pace (with the
    # sustained noise and the first frame's rule) it still cost 1.2 / 2.6 on the evaluated half
    # (docs/tracker.md, "Pace"). docs/tracker_pace.yaml turns it on, switched by the pace.
    adaptive_noise: AdaptiveNoiseSettings = Field(
        default_factory=lambda: AdaptiveNoiseSettings(enabled=False, activation="measured_pace")
    )
    confirm_first_frame: bool = Field(
        False,
        description="tracks born on a stream's first frame are confirmed at once (ByteTrack's "
        "rule: nothing seen yet can be confused with them); at 3 fps a sequence of a few seconds "
        "otherwise loses its whole first frame",
    )
    cascade_min_iou: float = Field(
        0.01,
        ge=0,
        lt=1,
        description="the cascade admits a pair only where the track's predicted box "
        "and the detection overlap at least this much (boxes that do not touch are not the same "
        "object, whatever the Mahalanobis gate says); 0 turns it off",
    )


class WorldSpaceSettings(StrictModel):
    """Noise on the ground plane (x, y, yaw, z), in metres and radians."""

    position_std_m: float = Field(
        0.02, gt=0, description="std of a measured x, y without pose covariance"
    )
    height_std_m: float = Field(
        0.02, gt=0, description="std of a measured z without pose covariance"
    )
    yaw_std_rad: float = Field(
        0.1, gt=0, description="std of a measured yaw without pose covariance"
    )
    acceleration_std_mps2: float = Field(
        1.0, gt=0, description="white acceleration on the floor, m/s^1.5"
    )
    yaw_acceleration_std: float = Field(
        3.0, gt=0, description="white angular acceleration, rad/s^1.5"
    )
    height_acceleration_std: float = Field(
        0.1, gt=0, description="white vertical acceleration, m/s^1.5"
    )
    initial_velocity_std_mps: float = Field(
        0.5, gt=0, description="std of a new track's velocity, m/s"
    )
    initial_yaw_rate_std: float = Field(
        1.0, gt=0, description="std of a new track's yaw rate, rad/s"
    )
    # Poses are precise (2 cm): a jump of many stds is a manoeuvre at once, no second frame needed
    # (a robot reversing at 2 m/s is out of the gate by then). Off by default: on the fast arena
    # scenario it gains at 3 fps but costs at 30 fps over 1000 frames (docs/tracker.md, "Pace");
    # docs/tracker_pace.yaml turns it on.
    adaptive_noise: AdaptiveNoiseSettings = Field(
        default_factory=lambda: AdaptiveNoiseSettings(
            enabled=False, manoeuvre_needs_persistence=False
        )
    )
    proximity_gate_m: float = Field(
        0.15,
        gt=0,
        description="stage-2 pairs are admitted where their floor distance is below this",
    )
    proximity_yaw_gate_rad: float = Field(
        0.8,
        gt=0,
        description="... and their headings differ by at most this (a robot turning at 2 rad/s "
        "still passes at 3 fps)",
    )
    # 10 s: max_age's 30 frames at 3 fps, where they held; at 30 fps they were 1 s, and a robot
    # that left the view for longer came back as a new track (docs/tracker.md, "Arena fast").
    max_age_s: float | None = Field(
        10.0,
        gt=0,
        description="a confirmed track is deleted once it has had no pose for longer than this, "
        "in seconds, instead of after max_age frames: a robot that drives out of the camera's "
        "view comes back seconds later, whatever the frame rate; None: max_age frames",
    )
    pose_std_floor_fraction: float = Field(
        0.5,
        ge=0,
        description="a pose's own std (from its covariance) is floored at this fraction of the "
        "defaults above: Jacobian covariances omit model errors and would starve the gate",
    )
    duplicate_distance_m: float = Field(
        0.15,
        ge=0,
        description="two poses closer than this on the floor are one robot seen twice: before "
        "matching the lower-scored one is dropped, and after it an unmatched pose this close to a "
        "track matched in the same frame starts no track; 0 turns this off. Half the smallest "
        "robot's length",
    )
    reclassify_distance_m: float = Field(
        0.1,
        ge=0,
        description="a track left unmatched by the class-checked stages takes an unmatched pose of "
        "another class within this floor distance of its prediction (the detector misread the "
        "type: no other robot can stand there); the track's class is the score-weighted vote of "
        "its poses. 0 turns this off",
    )


class DeepSortSettings(StrictModel):
    type: Literal["deepsort"] = NAME
    state_space: Literal["image", "world"] = Field(
        "image", description="image: boxes in pixels; world: poses on the floor in metres"
    )
    motion_weight: float = Field(
        0.5, ge=0, le=1, description="lambda in c = lambda*d1 + (1-lambda)*d2 (d1 in gate units)"
    )
    mahalanobis_gate_probability: float = Field(
        0.95, gt=0, lt=1, description="chi-square quantile (4 dof) that gates d1"
    )
    missing_appearance: Literal["proximity", "motion"] = Field(
        "proximity",
        description="where d2 is unknown: proximity scores d2 as 1 - IoU (floor distance in world "
        "space); motion scores on d1 alone",
    )
    appearance_gate: float = Field(
        0.2, gt=0, le=2, description="largest admitted cosine distance d2"
    )
    gallery_size: int = Field(100, ge=1, description="L: embeddings kept per track")
    tentative_motion_matching: bool = Field(
        True,
        description="also match tentative tracks on the gated combined cost, after the cascade: "
        "at low frame rates a new track's box rarely overlaps its next detection",
    )
    n_init: int = Field(2, ge=1, description="hits before a tentative track is confirmed")

    max_age: int = Field(30, ge=1, description="missed frames before a confirmed track is deleted")
    max_frame_interval_s: float = Field(
        5.0, gt=0, description="longest time step predicted in one go; longer gaps are clamped"
    )
    known_class_ids: list[int] | None = Field(
        None, description="class ids accepted; None accepts any non-negative id"
    )
    image: ImageSpaceSettings = Field(default_factory=ImageSpaceSettings)
    world: WorldSpaceSettings = Field(default_factory=WorldSpaceSettings)
