"""Command-line values shared by the commands."""

from __future__ import annotations

from .errors import ConfigError


def integer_list(text: str, flag: str, minimum: int | None = 1) -> list[int]:
    """'1,2,5' -> [1, 2, 5]; ConfigError naming the flag for anything else (or values < minimum)."""
    try:
        values = [int(part) for part in text.split(",") if part.strip()]
    except ValueError as error:
        raise ConfigError(f"{flag} takes comma-separated integers, got {text!r}") from error
    if not values:
        raise ConfigError(f"{flag} needs at least one value, got {text!r}")
    if minimum is not None and any(v < minimum for v in values):
        raise ConfigError(f"{flag} takes integers >= {minimum}, got {text!r}")
    return values
