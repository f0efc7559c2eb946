"""The handler behind `fleetsight eval tracking`: parse, run every gap, print, write."""

from __future__ import annotations

import argparse
import sys
from functools import partial
from typing import Any

from tqdm import tqdm

from fleetsight.common.arguments import integer_list
from fleetsight.common.errors import ConfigError
from fleetsight.common.settings import describe_validation_error, read_config_file

from .box_trackers import make_box_tracker
from .harness import evaluate_gaps
from .mot import read_sequences
from .report import ablation_table, as_document, markdown_table, plot_hota, write_json
from .settings import DeepSortBenchmarkSettings


def run_eval_tracking(arguments: argparse.Namespace) -> int:
    gaps = parse_gaps(arguments.gaps)
    if arguments.speedup < 1:
        raise ConfigError(f"--speedup must be an integer >= 1, got {arguments.speedup}")
    if getattr(arguments, "ablation", None) is not None:
        from .ablation import run_ablation

        return run_ablation(arguments, gaps, _benchmark_settings(arguments), _report_ablation)
    if arguments.arena:
        return _run_arena(arguments, gaps)
    if arguments.data is None:
        raise ConfigError("eval tracking needs --data DIR (or --arena --seeds S1,...)")
    if arguments.scenario != "default":
        raise ConfigError("--scenario picks an arena scenario: give it with --arena")
    settings = _benchmark_settings(arguments)
    sequences = read_sequences(arguments.data, arguments.det)
    make_tracker = partial(make_box_tracker, arguments.tracker, settings=settings)
    make_tracker(30.0)  # a missing peer package fails here, before any work
    with tqdm(
        total=len(gaps) * len(sequences), desc=f"{arguments.tracker}", unit="seq", file=sys.stderr
    ) as bar:
        results = evaluate_gaps(
            make_tracker,
            sequences,
            arguments.split,
            gaps,
            arguments.speedup,
            on_gap=lambda gap: bar.set_postfix(n=gap),
            on_sequence=lambda _: bar.update(),
        )
    document = as_document(
        arguments.tracker,
        str(arguments.data),
        arguments.det,
        arguments.split,
        results,
        speedup=arguments.speedup,
    )
    pace = f" speedup {arguments.speedup}" if arguments.speedup != 1 else ""
    _report(arguments, document, f"{arguments.data.name} {arguments.det} {arguments.split}{pace}")
    return 0


def _run_arena(arguments: argparse.Namespace, gaps: list[int]) -> int:
    """Render evaluation seeds, perceive them once, then track every gap."""
    from .arena import (
        ARENA_FRAMES,
        DEFAULT_ARENA_SEEDS,
        WORLD_TRACKERS,
        evaluate_box_gap,
        evaluate_world_gap,
        parse_seeds,
        perceive,
        world_tracker_factory,
    )

    if arguments.speedup != 1:
        raise ConfigError(
            "--speedup plays MOT data faster; with --arena use --scenario fast for fast robots"
        )
    if arguments.seeds and arguments.tuning_seeds:
        raise ConfigError(
            "give --seeds (evaluation) or --tuning-seeds (parameter choice), not both"
        )
    tuning = arguments.tuning_seeds is not None
    seeds = (
        parse_seeds(arguments.tuning_seeds or arguments.seeds, tuning)
        if (tuning or arguments.seeds)
        else list(DEFAULT_ARENA_SEEDS)
    )
    settings = _benchmark_settings(arguments)
    make_tracker = partial(make_box_tracker, arguments.tracker, settings=settings)
    on_floor = arguments.tracker in WORLD_TRACKERS
    # A missing peer package or a bad weight file fails here, before any rendering.
    make_floor_tracker = world_tracker_factory(arguments.tracker, settings) if on_floor else None
    if make_floor_tracker is None:
        make_tracker(30.0)
    frames = arguments.arena_frames or ARENA_FRAMES
    perceived = [
        perceive(seed, frames, arguments.model, arguments.scenario, arguments.arena_cache)
        for seed in seeds
    ]
    results = [
        evaluate_world_gap(perceived, gap, make_floor_tracker)
        if make_floor_tracker is not None
        else evaluate_box_gap(perceived, gap, make_tracker)
        for gap in gaps
    ]
    data = f"arena {'tuning ' if tuning else ''}seeds {','.join(map(str, seeds))} ({frames} frames)"
    if arguments.scenario != "default":
        data += f", scenario {arguments.scenario}"
    document = as_document(
        arguments.tracker, data, "network", "all", results, scenario=arguments.scenario
    )
    _report(arguments, document, data)
    return 0


def _report(arguments: argparse.Namespace, document: dict[str, Any], title: str) -> None:
    print(
        title
        if arguments.arena
        else f"{arguments.data} det={arguments.det} split={arguments.split}"
        + (f" speedup {arguments.speedup}" if arguments.speedup != 1 else "")
    )
    print(markdown_table([document]))
    if arguments.json is not None:
        write_json(document, arguments.json)
    plot = arguments.plot or (
        arguments.json.with_suffix(".png") if arguments.json is not None else None
    )
    if plot is not None:
        plot_hota([document], plot, title)


def _report_ablation(arguments: argparse.Namespace, documents: list[dict[str, Any]]) -> None:
    print(f"{arguments.data} det={arguments.det} split={arguments.split}: GLoMOT ablation")
    print(ablation_table(documents))
    if arguments.json is not None:
        write_json(documents, arguments.json)


def parse_gaps(text: str) -> list[int]:
    return integer_list(text, "--gaps")


def _benchmark_settings(arguments: argparse.Namespace) -> DeepSortBenchmarkSettings:
    if arguments.config is None:
        return DeepSortBenchmarkSettings()
    import pydantic

    try:
        return DeepSortBenchmarkSettings(**read_config_file(arguments.config))
    except pydantic.ValidationError as error:
        raise ConfigError(
            describe_validation_error(error, f"config file {arguments.config}")
        ) from error
