"""The fine-tuning flags of `fleetsight train detector --coco LABELS.json --images DIR`.

The train command itself lives in detector/commands.py; it calls `add_arguments(parser)` once and,
when `arguments.coco` is set, hands over to `run(arguments)` (which uses the train command's own
--steps, --batch, --out, --seed and --threads).
"""

from __future__ import annotations

import argparse
from pathlib import Path

DEFAULT_STEPS = 300
DEFAULT_OUT_NAME = "keypointnet_finetuned.pt"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--coco", type=Path, metavar="LABELS.json",
                        help="fine-tune on these COCO-keypoint labels (registry robot and keypoint names)")
    parser.add_argument("--images", type=Path, metavar="DIR", help="folder the labels' file_name entries are in")
    parser.add_argument("--from", dest="finetune_from", type=Path,
                        help="with --coco: weights to start from (default: the shipped weights)")
    parser.add_argument("--arena-share", type=float, default=0.5,
                        help="with --coco: fraction of each batch rendered by the arena (default 0.5)")
    parser.add_argument("--finetune-lr", type=float, default=3e-4,
                        help="with --coco: peak learning rate (default 3e-4: the weights start good)")


def run(arguments: argparse.Namespace) -> int:
    from fleetsight.common.errors import ConfigError

    from ..model_file import DEFAULT_WEIGHTS_PATH
    from .loop import FineTuner, FinetuneConfig

    if arguments.images is None:
        raise ConfigError("--coco LABELS.json needs --images DIR")
    weights = arguments.finetune_from or DEFAULT_WEIGHTS_PATH
    out = arguments.out or arguments.coco.parent / DEFAULT_OUT_NAME
    config = FinetuneConfig(weights=weights, labels=arguments.coco, images=arguments.images, out=out,
                            steps=arguments.steps or DEFAULT_STEPS, batch=arguments.batch,
                            arena_share=arguments.arena_share, learning_rate=arguments.finetune_lr,
                            seed=arguments.seed, threads=arguments.threads)
    print(f"wrote {FineTuner(config).run()}")
    return 0
