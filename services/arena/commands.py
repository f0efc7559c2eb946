"""`fleetsight sim export`, `fleetsight sim contact-sheet` and `fleetsight bench sim`."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING

from .settings import ExportSettings  # a leaf: the flags' defaults, without the renderer

if TYPE_CHECKING:
    from fleetsight.cli import CommandRegistry

    from .settings import ArenaConfig


def register(registry: CommandRegistry) -> None:
    _register_export(registry)
    _register_contact_sheet_and_bench(registry)


def _register_export(registry: CommandRegistry) -> None:
    export = registry.noun(
        "sim", "export", help="render a sequence with COCO, MOT and pose ground truth"
    )
    default = ExportSettings()
    export.add_argument(
        "--robots", type=int, default=default.robots, help=f"1-20 robots (default {default.robots})"
    )
    export.add_argument(
        "--frames",
        type=int,
        default=default.frames,
        help=f"frames to write (default {default.frames})",
    )
    export.add_argument(
        "--height",
        type=float,
        default=default.height_m,
        help=f"camera height, metres (default {default.height_m:g})",
    )
    export.add_argument(
        "--fps",
        type=float,
        default=default.fps,
        help=f"simulation frame rate (default {default.fps:g})",
    )
    export.add_argument(
        "--seed",
        type=int,
        default=default.seed,
        help="below 10000: a training sequence; 10000 and up: an evaluation one",
    )
    export.add_argument("--out", type=Path, required=True, help="output folder, new or empty")
    export.add_argument(
        "--overwrite",
        action="store_true",
        help="--out holds a previous export: remove the files an export writes there first "
        "(frames, ground truth; nothing else)",
    )
    export.add_argument(
        "--keyframe-every",
        type=int,
        default=default.keyframe_every,
        help="keep every n-th frame: a low-frame-rate sequence at fps / n",
    )
    export.add_argument(
        "--format", choices=("png", "jpg"), default=default.image_format, help="image files"
    )
    export.add_argument(
        "--depth", action="store_true", help="also write aligned depth (16-bit PNG, mm)"
    )
    export.add_argument(
        "--floor",
        default="random",
        help="floor style: random (training's mix), tiles, concrete, planks, checker, speckle, or "
        "stripes (held out of training: a new domain)",
    )
    export.add_argument(
        "--light-gain",
        type=_gain_range,
        metavar="LOW,HIGH",
        help="light gain range (the arena default is 0.8,1.15; training draws within 0.6-1.4)",
    )
    export.set_defaults(handler=_export)


def _register_contact_sheet_and_bench(registry: CommandRegistry) -> None:
    sheet = registry.noun(
        "sim", "contact-sheet", help="frames at 0.5, 1.5 and 2.5 m with truth drawn"
    )
    sheet.add_argument(
        "--out", type=Path, help="default docs/arena/contact_sheet.png (crowded.png)"
    )
    sheet.add_argument(
        "--crowded",
        action="store_true",
        help="one frame of the tracking benchmark's crowded scenario (20 robots, 2.5 m up) instead",
    )
    sheet.set_defaults(handler=_contact_sheet)

    bench = registry.noun(
        "bench", "sim", help="renderer frames per second at 640x480 and 1920x1080"
    )
    bench.add_argument("--seconds", type=float, default=3.0, help="time per configuration")
    bench.add_argument(
        "--json", type=Path, help='write {"runs": [{"frame", "robots", "fps"}, ...]}'
    )
    bench.set_defaults(handler=_bench)


def _gain_range(text: str) -> tuple[float, float]:
    try:
        low, high = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--light-gain takes LOW,HIGH, e.g. 1.6,1.8; got {text!r}"
        ) from None
    if not 0 < low <= high:
        raise argparse.ArgumentTypeError(f"--light-gain needs 0 < LOW <= HIGH, got {text!r}")
    return low, high


def _render_override(floor: str, light_gain: tuple[float, float] | None) -> ArenaConfig:
    import pydantic

    from fleetsight.common.errors import FleetSightError

    from .settings import ArenaConfig

    render: dict[str, object] = {"floor_style": floor}
    if light_gain is not None:
        render["lighting"] = {"gain": light_gain}
    try:
        return ArenaConfig.model_validate({"render": render})
    except pydantic.ValidationError as error:
        raise FleetSightError(f"--floor {floor!r}: {error.errors()[0]['msg']}") from None


def _export(arguments: argparse.Namespace) -> int:
    from fleetsight.common.errors import FleetSightError

    from .export import export_sequence
    from .seeds import is_evaluation_seed

    if not 1 <= arguments.robots <= 20:
        raise FleetSightError(f"--robots must be 1..20, got {arguments.robots}")
    if arguments.frames < 1 or arguments.keyframe_every < 1:
        raise FleetSightError("--frames and --keyframe-every must be at least 1")
    sequence = ExportSettings(
        robots=arguments.robots,
        frames=arguments.frames,
        height_m=arguments.height,
        fps=arguments.fps,
        seed=arguments.seed,
        purpose="evaluation" if is_evaluation_seed(arguments.seed) else "training",
        image_format=arguments.format,
        keyframe_every=arguments.keyframe_every,
        write_depth=arguments.depth,
    )
    summary = export_sequence(
        arguments.out,
        sequence,
        config=_render_override(arguments.floor, arguments.light_gain),
        progress=True,
        overwrite=arguments.overwrite,
    )
    print(
        f"wrote {summary['frames']} frames at {summary['fps']:g} fps, "
        f"{summary['annotations']} COCO annotations, {summary['mot_rows']} MOT rows to "
        f"{summary['out_dir']}"
    )
    return 0


def _contact_sheet(arguments: argparse.Namespace) -> int:
    from .contact_sheet import main

    main(
        ([str(arguments.out)] if arguments.out else [])
        + (["--crowded"] if arguments.crowded else [])
    )
    return 0


def _bench(arguments: argparse.Namespace) -> int:
    from tabulate import tabulate

    from .benchmark import benchmark_renderer

    runs = benchmark_renderer(seconds=arguments.seconds)
    print(
        tabulate(
            [[r["frame"], r["robots"], r["fps"], r["render_only_fps"]] for r in runs],
            headers=["frame", "robots", "fps (render + truth)", "fps (image only)"],
            tablefmt="github",
        )
    )
    if arguments.json:
        arguments.json.write_text(json.dumps({"runs": runs}, indent=2) + "\n")
    return 0
