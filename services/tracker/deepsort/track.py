"""One track's filter state and life cycle (tentative -> confirmed -> deleted)."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

from .gallery import AppearanceGallery


class Life(StrEnum):
    TENTATIVE = "tentative"
    CONFIRMED = "confirmed"
    DELETED = "deleted"


@dataclass
class TrackRecord:
    """mean (8,) and covariance (8, 8) in the tracker's state space.

    noise_scale (4,) multiplies the space's acceleration variance for this track (grown by
    surprising measurements, shrunk back by calm ones).
    age counts frames since birth, hits the frames with a match, time_since_update the frames
    since the last match (1 right after a prediction of a track matched last frame), lost_s the
    seconds since the last match (the frame intervals predicted over since).
    """

    track_id: int
    class_id: int
    class_name: str
    mean: np.ndarray
    covariance: np.ndarray
    gallery: AppearanceGallery
    life: Life = Life.TENTATIVE
    age: int = 1
    hits: int = 1
    time_since_update: int = 0
    lost_s: float = 0.0
    last_box_xyxy: np.ndarray | None = field(default=None, repr=False)
    class_votes: dict[int, float] = field(default_factory=dict)
    class_names: dict[int, str] = field(default_factory=dict, repr=False)
    # Per-component scale (4,) of the acceleration variance, >= 1 (settings.AdaptiveNoiseSettings).
    noise_scale: np.ndarray = field(default_factory=lambda: np.ones(4), repr=False)
    # The last update's residual per component in units of its std (4,): a manoeuvre pushes the
    # residuals the same way twice running, a detector's glitch does not.
    last_innovation: np.ndarray = field(default_factory=lambda: np.zeros(4), repr=False)

    def vote_class(self, class_id: int, class_name: str, weight: float) -> None:
        """Add an observation's class, weighted by its score; the track's class is the leader.

        A detector that misreads a robot's type now and then (two mecanum variants look alike
        from above) then cannot relabel a track that has been seen rightly for longer."""
        votes = self.class_votes
        votes[class_id] = votes.get(class_id, 0.0) + weight
        self.class_names[class_id] = class_name
        # Only the class just voted for can overtake the leader (a tie keeps the leader).
        if class_id != self.class_id and votes[class_id] > votes.get(self.class_id, 0.0):
            self.class_id, self.class_name = class_id, class_name

    @property
    def is_confirmed(self) -> bool:
        return self.life is Life.CONFIRMED

    @property
    def wire_state(self) -> str:
        """The proto's state: a confirmed track missed this frame is 'lost'."""
        if self.life is Life.CONFIRMED and self.time_since_update > 0:
            return "lost"
        return self.life.value

    def mark_hit(self, n_init: int) -> None:
        self.hits += 1
        self.time_since_update = 0
        self.lost_s = 0.0
        if self.life is Life.TENTATIVE and self.hits >= n_init:
            self.life = Life.CONFIRMED

    def mark_missed(self, max_age: int, max_age_s: float | None = None) -> None:
        """A miss: a tentative track dies, a confirmed one once missed for more than max_age
        frames, or, where max_age_s is given, for more than max_age_s seconds instead."""
        # A tentative track gets no second chance: a false positive rarely repeats in place.
        too_old = self.time_since_update > max_age if max_age_s is None else self.lost_s > max_age_s
        if self.life is Life.TENTATIVE or too_old:
            self.life = Life.DELETED
