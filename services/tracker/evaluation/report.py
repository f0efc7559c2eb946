"""The harness's outputs: a Markdown table, the JSON document, a PNG of HOTA against the gap."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from .harness import GapResult
from .scoring import METRICS


def as_document(
    tracker: str,
    data: str,
    det: str,
    split: str,
    results: list[GapResult],
    speedup: int = 1,
    scenario: str | None = None,
) -> dict[str, Any]:
    """{"tracker", "data", "det", "split", "speedup", ["scenario" (arena),]
    "gaps": {"1": {HOTA, DetA, AssA, IDF1, MOTA, IDSW}, ...}}."""
    extra = {} if scenario is None else {"scenario": scenario}
    return {
        "tracker": tracker,
        "data": data,
        "det": det,
        "split": split,
        "speedup": speedup,
        **extra,
        "gaps": {
            str(r.gap): {**r.metrics, "sequences": r.sequences, "frames": r.frames} for r in results
        },
    }


def markdown_table(documents: list[dict[str, Any]]) -> str:
    """One row per (tracker, gap), the metrics as columns."""
    header = "| tracker | n | " + " | ".join(METRICS) + " |"
    lines = [header, "|" + "---|" * (len(METRICS) + 2)]
    for document in documents:
        for gap, metrics in document["gaps"].items():
            cells = [f"{metrics[m]:.1f}" if m != "IDSW" else f"{metrics[m]:d}" for m in METRICS]
            lines.append(f"| {document['tracker']} | {gap} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_json(document: dict[str, Any] | list[dict[str, Any]], path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(document, indent=2) + "\n", encoding="utf-8")


def plot_hota(documents: list[dict[str, Any]], path: Path, title: str) -> None:
    """HOTA against the gap n, one line per tracker."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(figsize=(6, 4))
    for document in documents:
        gaps = sorted(int(g) for g in document["gaps"])
        axes.plot(
            gaps,
            [document["gaps"][str(g)]["HOTA"] for g in gaps],
            marker="o",
            label=document["tracker"],
        )
    axes.set_xscale("log")
    axes.set_xticks(gaps, [str(g) for g in gaps])
    axes.set_xlabel("gap n (every n-th frame kept)")
    axes.set_ylabel("HOTA (%)")
    axes.set_title(title)
    axes.grid(True, alpha=0.3)
    axes.legend()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


def ablation_table(documents: list[dict[str, Any]]) -> str:
    """One row per variant: its switches, then HOTA and IDF1 at every gap."""
    gaps = list(documents[0]["gaps"]) if documents else []
    header = "| variant | NM | SMP | PD (size, pos, occ) | " + " | ".join(
        f"HOTA n={g} | IDF1 n={g}" for g in gaps
    )
    lines = [header + " |", "|" + "---|" * (4 + 2 * len(gaps))]
    for d in documents:
        marks = ["✓" if d["NM"] else "", "✓" if d["SMP"] else ""]
        depth = ", ".join(f"{w:g}" for w in d["PD"]) if any(d["PD"]) else "off"
        cells = [f"{d['gaps'][g]['HOTA']:.1f} | {d['gaps'][g]['IDF1']:.1f}" for g in gaps]
        lines.append(
            f"| {d['variant']} | {marks[0]} | {marks[1]} | {depth} | " + " | ".join(cells) + " |"
        )
    return "\n".join(lines)
