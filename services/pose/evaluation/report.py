"""Tables 2/3-style summaries, the JSON layout of issue 5, and the error-over-time plot."""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from .metrics import AXES, ErrorSummary
from .scenarios import PoseRecord

_POSITION_AXES, _ANGLE_AXES = AXES[:3], AXES[3:]


def summarize(
    records_by_variant: dict[str, list[PoseRecord]],
) -> dict[str, dict[str, dict[str, Any]]]:
    """{height "1.5": {variant: {mean_abs_error, max_abs_error, poses, missed}}}."""
    by_height: dict[str, dict[str, dict[str, Any]]] = defaultdict(dict)
    for variant, records in records_by_variant.items():
        summaries: dict[str, ErrorSummary] = defaultdict(ErrorSummary)
        for record in records:
            summaries[f"{record.height_m:g}"].add(record.errors)
        for height, summary in summaries.items():
            by_height[height][variant] = summary.as_dict()
    return dict(sorted(by_height.items(), key=lambda item: float(item[0])))


def markdown_tables(by_height: dict[str, dict[str, dict[str, Any]]], variant: str) -> str:
    """The seed's Table 2 (position, m) and Table 3 (angle, deg) for one variant, plus counts."""
    lines = [
        f"**{variant}** — position error (m)",
        "",
        "| camera height (m) | "
        + " | ".join(f"mean {a[0]} | max {a[0]}" for a in _POSITION_AXES)
        + " | poses | missed |",
        "|" + "---|" * 9,
    ]
    for height, variants in by_height.items():
        if variant in variants:
            lines.append(_row(height, variants[variant], _POSITION_AXES, "{:.4f}", counts=True))
    lines += [
        "",
        f"**{variant}** — angle error (°)",
        "",
        "| camera height (m) | "
        + " | ".join(f"mean {a.split('_')[0]} | max {a.split('_')[0]}" for a in _ANGLE_AXES)
        + " |",
        "|" + "---|" * 7,
    ]
    for height, variants in by_height.items():
        if variant in variants:
            lines.append(_row(height, variants[variant], _ANGLE_AXES, "{:.2f}", counts=False))
    return "\n".join(lines)


def _row(
    height: str, summary: dict[str, Any], axes: tuple[str, ...], pattern: str, counts: bool
) -> str:
    cells = []
    for axis in axes:
        for key in ("mean_abs_error", "max_abs_error"):
            value = summary[key][axis]
            cells.append("—" if value is None else pattern.format(value))
    if counts:
        cells += [str(summary["poses"]), str(summary["missed"])]
    return f"| {height} | " + " | ".join(cells) + " |"


def plot_errors_over_time(records_by_variant: dict[str, list[PoseRecord]], path: Path) -> Path:
    """PNG: per height, position error (mm) and yaw error (deg) of every pose against time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    heights = sorted({r.height_m for records in records_by_variant.values() for r in records})
    figure, axes = plt.subplots(
        2, max(len(heights), 1), figsize=(5 * max(len(heights), 1), 7), squeeze=False
    )
    for column, height in enumerate(heights):
        for variant, records in records_by_variant.items():
            chosen = [r for r in records if r.height_m == height and r.errors is not None]
            times = np.array([r.time_s for r in chosen])
            errors = np.array([r.errors for r in chosen]).reshape(-1, 6)
            axes[0, column].plot(
                times, np.linalg.norm(errors[:, :3], axis=1) * 1000, ".", ms=2, label=variant
            )
            axes[1, column].plot(times, errors[:, 5], ".", ms=2, label=variant)
        axes[0, column].set_title(f"camera {height:g} m")
        axes[0, column].set_ylabel("position error (mm)")
        axes[1, column].set_ylabel("yaw error (deg)")
        axes[1, column].set_xlabel("time (s)")
        axes[0, column].legend(fontsize=7)
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path


def failure_reasons(records: Iterable[PoseRecord]) -> dict[str, int]:
    counts: dict[str, int] = defaultdict(int)
    for record in records:
        if record.reason is not None:
            counts[record.reason.split(":", 1)[0]] += 1
    return dict(sorted(counts.items()))
