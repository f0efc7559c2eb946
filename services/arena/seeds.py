"""The training/evaluation seed split: training data only ever comes from seeds below 10,000.

Evaluation sequences use seeds >= EVALUATION_SEED_START, so no evaluation frame can leak into a
training set as long as training code calls `require_training_seed`.
"""

from __future__ import annotations

from fleetsight.common.errors import FleetSightError

EVALUATION_SEED_START = 10_000


class ArenaError(FleetSightError):
    """Base of the arena's errors."""


class SeedSplitError(ArenaError, ValueError):
    """A seed from the wrong side of the training/evaluation split."""


def is_evaluation_seed(seed: int) -> bool:
    return int(seed) >= EVALUATION_SEED_START


def require_training_seed(seed: int) -> int:
    """Return `seed` if it may be used to render training data, else raise SeedSplitError."""
    if int(seed) < 0 or is_evaluation_seed(seed):
        raise SeedSplitError(
            f"seed {seed} is not a training seed: training data must use seeds in "
            f"[0, {EVALUATION_SEED_START}); seeds >= {EVALUATION_SEED_START} are reserved for "
            "evaluation"
        )
    return int(seed)


def require_evaluation_seed(seed: int) -> int:
    """Return `seed` if it belongs to the evaluation range, else raise SeedSplitError."""
    if not is_evaluation_seed(seed):
        raise SeedSplitError(
            f"seed {seed} is a training seed; evaluation sequences use seeds >= "
            f"{EVALUATION_SEED_START}"
        )
    return int(seed)
