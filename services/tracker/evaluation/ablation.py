"""`fleetsight eval tracking --tracker glomot --ablation [DIR]`: every trained variant, each gap.

Each variant of glomot/ablation.py whose weight file is in DIR runs through the same harness as
`--tracker glomot` with its own settings (NM, pseudo-depth weights) and its own network; the
result is one document per variant, the tracker's `--json` layout plus the variant's switches.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

from tqdm import tqdm

from fleetsight.common.errors import ConfigError

from ..glomot.ablation import ABLATION_WEIGHTS, Variant, variants_in
from ..glomot.network import load_weights
from .box_trackers import make_box_tracker
from .harness import evaluate_gaps
from .mot import read_sequences
from .report import as_document
from .settings import DeepSortBenchmarkSettings

Reporter = Callable[[argparse.Namespace, list[dict[str, Any]]], None]


def run_ablation(
    arguments: argparse.Namespace,
    gaps: list[int],
    settings: DeepSortBenchmarkSettings,
    report: Reporter,
) -> int:
    if arguments.tracker != "glomot":
        raise ConfigError("--ablation runs GLoMOT's variants: give it with --tracker glomot")
    if arguments.arena or arguments.data is None:
        raise ConfigError("--ablation runs on MOT data: give --data DIR (not --arena)")
    folder = ABLATION_WEIGHTS if arguments.ablation == "shipped" else Path(arguments.ablation)
    variants = variants_in(folder)
    for item in variants:
        _check_variant_file(item, folder)
    sequences = read_sequences(arguments.data, arguments.det)
    documents = []
    with tqdm(
        total=len(variants) * len(gaps) * len(sequences), desc="ablation", file=sys.stderr
    ) as bar:
        for item in variants:
            glomot = item.settings(settings.glomot).model_copy(
                update={"weights": str(item.weights_in(folder))}
            )
            variant_settings = settings.model_copy(update={"glomot": glomot})
            make_tracker = partial(make_box_tracker, "glomot", settings=variant_settings)
            results = evaluate_gaps(
                make_tracker,
                sequences,
                arguments.split,
                gaps,
                arguments.speedup,
                on_gap=partial(_show_gap, bar, item.name),
                on_sequence=lambda _: bar.update(),
            )
            document = as_document(
                "glomot",
                str(arguments.data),
                arguments.det,
                arguments.split,
                results,
                speedup=arguments.speedup,
            )
            documents.append({**item.describe(), **document})
    report(arguments, documents)
    return 0


def _show_gap(bar: tqdm[Any], variant: str, gap: int) -> None:
    bar.set_postfix(variant=variant, n=gap)


def _check_variant_file(item: Variant, folder: Path) -> None:
    """The file must be that variant's (its metadata names it and its network's kind)."""
    model = load_weights(item.weights_in(folder))
    if model.metadata.get("variant") != item.name:
        raise ConfigError(
            f"{item.weights_in(folder)}: trained as variant {model.metadata.get('variant')!r}, "
            f"not {item.name!r} (train it with `fleetsight train glomot --variant {item.name}`)"
        )
    if model.arch.message_passing != item.message_passing:
        raise ConfigError(f"{item.weights_in(folder)}: its network does not match {item.name!r}")
