"""The arena mode's perception chain: rendered frames -> detector -> pose -> boxes for the tracker.

The harness renders evaluation-seed arena sequences and hands each frame to a Chain; the chain
must read pixels only (never the simulator's truth). The trained detector does not exist yet, so
``default_chain`` refuses with the reason; when it exists, it returns the real chain and
`fleetsight eval tracking --arena --seeds` works unchanged.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from fleetsight.common.arguments import integer_list
from fleetsight.common.errors import FleetSightError


class ChainUnavailable(FleetSightError):
    """The detector -> pose chain that the arena benchmark runs is not available."""


class Chain(Protocol):
    def __call__(self, image_bgr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One frame (H, W, 3) uint8 -> boxes (N, 4) [x1, y1, x2, y2] pixels and scores (N,)."""


def default_chain() -> Chain:
    raise ChainUnavailable(
        "--arena needs the detector -> pose chain, which is not available yet (no trained detector "
        "is wired into this harness); score MOTChallenge folders with --data meanwhile"
    )


def parse_seeds(text: str) -> list[int]:
    """'10000,10001' -> [10000, 10001]; every seed must be an evaluation seed."""
    from fleetsight.arena.seeds import require_evaluation_seed

    seeds = integer_list(text, "--seeds", minimum=None)
    for seed in seeds:
        require_evaluation_seed(seed)
    return seeds
