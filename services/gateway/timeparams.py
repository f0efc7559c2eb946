"""Times in query parameters: Unix epoch seconds, or seconds relative to now when <= 0.

The bounds are declared in the parameters' schema (FastAPI checks them, a 422 names the
parameter): beyond MAX_EPOCH_S (year 5138) a value is a unit mistake (nanoseconds or ms).
"""

from __future__ import annotations

import time

MAX_EPOCH_S = 1e11
MAX_LOOKBACK_S = 86_400.0
TIME_DESCRIPTION = (
    "Unix epoch seconds (e.g. 1765950000.25), or seconds relative to now when <= 0 "
    "(-2.5 is 2.5 s ago)"
)


def instant_ns(value: float, now_ns: int | None = None) -> int:
    """``value`` seconds as Unix epoch nanoseconds (see the module docstring)."""
    now_ns = time.time_ns() if now_ns is None else now_ns
    if value <= 0:
        return now_ns + int(value * 1e9)
    return int(value * 1e9)
