"""Tables 2/3-style summaries, the JSON layout of issue 5, and the error-over-time plot."""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from .metrics import AXES, ErrorSummary
from .scenarios import PoseRecord

_POSITION_AXES = AXES[:3]


def summarize(
    records_by_variant: dict[str, list[PoseRecord]],
) -> dict[str, dict[str, dict[str, Any]]]:
    """{height "1.5": {variant: ErrorSummary.as_dict()}} over all records (all seeds pooled)."""
    by_height: dict[str, dict[str, dict[str, Any]]] = defaultdict(dict)
    for variant, records in records_by_variant.items():
        summaries: dict[str, ErrorSummary] = defaultdict(ErrorSummary)
        for record in records:
            summaries[f"{record.height_m:g}"].add(record.errors, record.unreliable)
        for height, summary in summaries.items():
            by_height[height][variant] = summary.as_dict()
    return dict(sorted(by_height.items(), key=lambda item: float(item[0])))


def summarize_by_seed(
    records_by_variant: dict[str, list[PoseRecord]],
) -> dict[str, dict[str, dict[str, dict[str, Any]]]]:
    """{seed "10000": {height "1.5": {variant: ErrorSummary.as_dict()}}}: `summarize` per seed."""
    seeds = sorted({r.seed for records in records_by_variant.values() for r in records})
    return {
        str(seed): summarize(
            {
                variant: [r for r in records if r.seed == seed]
                for variant, records in records_by_variant.items()
            }
        )
        for seed in seeds
    }


_STATISTICS = (
    ("mean_abs_error", "mean"),
    ("median_abs_error", "median"),
    ("p95_abs_error", "p95"),
    ("max_abs_error", "max"),
)


def markdown_tables(
    by_height: dict[str, dict[str, dict[str, Any]]],
    variant: str,
    by_seed: dict[str, dict[str, dict[str, dict[str, Any]]]] | None = None,
) -> str:
    """Position (mm) and angle (deg) |error| per axis as mean / median / p95 / max, with the
    gross-error count, pooled per height and, given by_seed, per seed and height."""
    rows = [
        (height, variants[variant]) for height, variants in by_height.items() if variant in variants
    ]
    seed_rows = [
        (f"{seed} | {height}", variants[variant])
        for seed, heights in (by_seed or {}).items()
        for height, variants in heights.items()
        if variant in variants
    ]
    statistics = " / ".join(label for _, label in _STATISTICS)
    lines = []
    for title, label_header, chosen in (
        ("all seeds", "camera height (m)", rows),
        ("per seed", "seed | camera height (m)", seed_rows),
    ):
        if not chosen:
            continue
        separators = label_header.count("|") + 1
        lines += [
            f"**{variant}** ({title}) — |error| {statistics}: position (mm), angle (°)",
            "",
            f"| {label_header} | "
            + " | ".join(a.split("_")[0] for a in AXES)
            + " | gross errors | unflagged | unreliable | poses | missed |",
            "|" + "---|" * (separators + len(AXES) + 5),
        ]
        lines += [_row(label, summary) for label, summary in chosen]
        lines.append("")
    return "\n".join(lines).rstrip("\n")


def _row(label: str, summary: dict[str, Any]) -> str:
    cells = []
    for axis in AXES:
        scale, pattern = (1000.0, "{:.1f}") if axis in _POSITION_AXES else (1.0, "{:.2f}")
        values = [summary[key][axis] for key, _ in _STATISTICS]
        cells.append(" / ".join("—" if v is None else pattern.format(v * scale) for v in values))
    cells += [
        str(summary[key])
        for key in ("gross_errors", "gross_errors_unflagged", "unreliable", "poses", "missed")
    ]
    return f"| {label} | " + " | ".join(cells) + " |"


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


def plot_error_distribution(records_by_variant: dict[str, list[PoseRecord]], path: Path) -> Path:
    """PNG: per height (rows) and axis (columns), the fraction of poses whose |error| exceeds x
    (complementary CDF, log-log: the tails are the right end), one line per variant."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter

    heights = sorted({r.height_m for records in records_by_variant.values() for r in records})
    rows = max(len(heights), 1)
    figure, axes = plt.subplots(
        rows, len(AXES), figsize=(3.2 * len(AXES), 2.8 * rows), squeeze=False
    )
    for row, height in enumerate(heights):
        for variant, records in records_by_variant.items():
            chosen = [r.errors for r in records if r.height_m == height and r.errors is not None]
            if not chosen:
                continue
            errors = np.array(chosen).reshape(-1, 6)
            fraction = 1.0 - np.arange(len(errors)) / len(errors)
            for column, axis in enumerate(AXES):
                scale = 1000.0 if axis in _POSITION_AXES else 1.0
                values = np.maximum(np.sort(errors[:, column]) * scale, 1e-4)
                axes[row, column].step(values, fraction, where="post", label=variant, lw=1)
        for column, axis in enumerate(AXES):
            plot = axes[row, column]
            plot.set_xscale("log")
            plot.set_yscale("log")
            plot.xaxis.set_minor_formatter(NullFormatter())
            plot.yaxis.set_minor_formatter(NullFormatter())
            unit = "mm" if axis in _POSITION_AXES else "deg"
            plot.set_title(f"{height:g} m: |{axis.split('_')[0]}| ({unit})", fontsize=9)
            if column == 0:
                plot.set_ylabel("fraction of poses ≥ x")
        axes[row, 0].legend(fontsize=6)
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=100)
    plt.close(figure)
    return path


def failure_reasons(records: Iterable[PoseRecord]) -> dict[str, int]:
    counts: dict[str, int] = defaultdict(int)
    for record in records:
        if record.reason is not None:
            counts[record.reason.split(":", 1)[0]] += 1
    return dict(sorted(counts.items()))
