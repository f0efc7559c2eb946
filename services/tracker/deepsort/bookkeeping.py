"""What a tracker instance owns besides its tracks: its ID source, its clock, its counters.

FrameClock turns frame numbers and capture times into time steps and refuses frames that would
corrupt the filter (a repeated frame, time running backwards). InputCounters tallies every
refusal by reason so the service can publish them in its status.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field

from fleetsight.common.errors import MessageRejected


class FrameRejected(MessageRejected):
    """A whole frame refused by the tracker; no track was touched."""

    reason = "frame_rejected"


@dataclass
class TrackIdAllocator:
    """Hands out track IDs 1, 2, 3, ... One instance per tracker, or one shared by a service's
    per-camera trackers so IDs stay unique across cameras."""

    next_id: int = 1

    def __call__(self) -> int:
        issued = self.next_id
        self.next_id += 1
        return issued


@dataclass
class FrameClock:
    """The last accepted frame (seq, capture time in seconds).

    resync_after_frames: a camera whose clock stepped back sends frames that are all older than
    the last accepted one; after this many in a row, each later than the one before by at most
    the frame interval limit, the clock follows them (noted ``clock_resync``) instead of refusing
    the camera for good. None: never (the algorithm alone, as the benchmarks run it).
    """

    last_seq: int | None = None
    last_time_s: float | None = None
    resync_after_frames: int | None = None
    # The current run of consistent frames behind the clock: first and last capture time, length.
    _run_first_s: float = field(default=0.0, repr=False)
    _run_last_s: float = field(default=0.0, repr=False)
    _run_length: int = field(default=0, repr=False)

    def advance(self, seq: int, time_s: float, max_interval_s: float) -> tuple[float, list[str]]:
        """Seconds since the last accepted frame (0 for the first) and notes to count.

        Raises FrameRejected for a non-finite time, a repeat, or a frame older than the last
        (until resync_after_frames of them in a row resynchronise the clock).
        A lower seq captured later is a camera that restarted its counter: re-sequenced, kept.
        """
        if not math.isfinite(time_s):
            raise FrameRejected(f"frame {seq} has capture time {time_s}", reason="non_finite_time")
        notes: list[str] = []
        if self.last_time_s is None or self.last_seq is None:
            dt_s = 0.0
        elif time_s == self.last_time_s:
            raise FrameRejected(f"frame {seq} at {time_s} s seen already", reason="duplicate")
        elif time_s < self.last_time_s:
            dt_s = self._behind_the_clock(seq, time_s, max_interval_s)
            notes.append("clock_resync")
        else:
            dt_s = time_s - self.last_time_s
            if seq <= self.last_seq:
                notes.append("resequenced")
            if dt_s > max_interval_s:
                notes.append("long_gap")
                dt_s = max_interval_s
        self._run_length = 0
        self.last_seq, self.last_time_s = seq, time_s
        return dt_s, notes

    def _behind_the_clock(self, seq: int, time_s: float, max_interval_s: float) -> float:
        """The time step of the frame that resynchronises the clock (the run's span, at most
        max_interval_s); FrameRejected for every frame before it."""
        if self._run_length and time_s == self._run_last_s:
            raise FrameRejected(f"frame {seq} at {time_s} s seen already", reason="duplicate")
        if self._run_length and 0 < time_s - self._run_last_s <= max_interval_s:
            self._run_length += 1
        else:  # a new run starts here
            self._run_first_s, self._run_length = time_s, 1
        self._run_last_s = time_s
        if self.resync_after_frames is None or self._run_length < self.resync_after_frames:
            raise FrameRejected(
                f"frame {seq} at {time_s} s is older than frame {self.last_seq} at "
                f"{self.last_time_s} s",
                reason="out_of_order" if seq < (self.last_seq or 0) else "time_backwards",
            )
        return min(time_s - self._run_first_s, max_interval_s)


@dataclass
class InputCounters:
    """Cumulative counts since the tracker started (or was restored)."""

    frames_processed: int = 0
    observations_accepted: int = 0
    frames_rejected: Counter[str] = field(default_factory=Counter)
    observations_rejected: Counter[str] = field(default_factory=Counter)
    notes: Counter[str] = field(default_factory=Counter)

    def rejected_by_reason(self) -> dict[str, int]:
        """Frame and observation refusals together, the shape ServiceStatus.rejected_by_reason
        takes."""
        return dict(self.frames_rejected + self.observations_rejected)

    def as_dict(self) -> dict[str, object]:
        return {
            "frames_processed": self.frames_processed,
            "observations_accepted": self.observations_accepted,
            "frames_rejected": dict(self.frames_rejected),
            "observations_rejected": dict(self.observations_rejected),
            "notes": dict(self.notes),
        }
