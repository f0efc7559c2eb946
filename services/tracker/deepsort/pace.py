"""A camera's measured pace: does its scene move faster than the fixed-noise filter expects?

The fixed white-acceleration noise was chosen at MOT17's pace. Where the scene moves that way,
the normalised squared residuals u = r^2 / S of tracks matched frame after frame stay small
(their median lies below the 0.69 of a consistent filter: the filter is cautious), and the
adaptive motion model (settings.AdaptiveNoiseSettings) has nothing to fix but reacts to
occlusions and detector noise. Where it moves faster (a panning camera, people running, the
same video played faster), the residuals grow. The meter keeps the planar u (the mean of the two
position components) of the last ``pace_window`` matches of confirmed tracks matched the frame
before too, and switches the adaptive model on once their median reaches ``pace_on_median``
(off again below ``pace_off_median``). Issue 13; docs/tracker.md, "Pace".

One meter serves one camera stream (one tracker instance); it is not saved with the tracker's
state: after a restart the pace is measured afresh, with the fixed noise meanwhile.
"""

from __future__ import annotations

import numpy as np

from .settings import AdaptiveNoiseSettings


class PaceMeter:
    """The rolling median of recent planar surprises, and the switch it drives."""

    def __init__(self, settings: AdaptiveNoiseSettings) -> None:
        self._on = settings.pace_on_median
        self._off = settings.pace_off_median
        self._always = settings.activation == "always"
        self._window = np.zeros(settings.pace_window)
        self._filled = 0
        self._next = 0
        self.active = self._always

    def add(self, surprise: np.ndarray) -> None:
        """Record the planar surprises u (K,) of this frame's matches and decide the switch: on
        when the window is full and its median reaches the on-threshold, off when it falls below
        the off-threshold."""
        # Always on, or on and latched (no off-threshold): nothing left to decide.
        if self._always or not len(surprise) or (self.active and not self._off):
            return
        size = len(self._window)
        values = surprise[-size:]
        positions = (self._next + np.arange(len(values))) % size
        self._window[positions] = values
        self._next = int((self._next + len(values)) % size)
        self._filled = min(self._filled + len(values), size)
        if self._filled < size:
            return
        median = float(np.partition(self._window, size // 2)[size // 2])
        if not self.active and median >= self._on:
            self.active = True
        elif self.active and median < self._off:
            self.active = False
