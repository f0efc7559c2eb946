"""The arena mode's seeds: evaluation seeds only (the chain itself is in arena.py)."""

from __future__ import annotations

from fleetsight.common.arguments import integer_list
from fleetsight.common.errors import FleetSightError


def parse_seeds(text: str) -> list[int]:
    """'10000,10001' -> [10000, 10001]; every seed must be an evaluation seed."""
    from fleetsight.arena.seeds import require_evaluation_seed

    seeds = integer_list(text, "--seeds", minimum=None)
    for seed in seeds:
        require_evaluation_seed(seed)
    return seeds
