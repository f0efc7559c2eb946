"""The fine-tuning flags of `fleetsight train detector --coco LABELS.json --images DIR`.

The train command itself lives in detector/commands.py; it calls `add_arguments(parser)` once and,
when `arguments.coco` is set, hands over to `run(arguments)` (which uses the train command's own
--steps, --batch, --out, --seed and --threads). The detector is fine-tuned first, then the
keypoint refiner on crops of the same labels (unless --skip-refiner).
"""

from __future__ import annotations

import argparse
from pathlib import Path

DEFAULT_STEPS = 300
DEFAULT_OUT_NAME = "keypointnet_finetuned.pt"
DEFAULT_REFINER_OUT_NAME = "keypoint_refiner_finetuned.pt"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--coco",
        type=Path,
        metavar="LABELS.json",
        help="fine-tune on these COCO-keypoint labels (registry robot and keypoint names)",
    )
    parser.add_argument(
        "--images", type=Path, metavar="DIR", help="folder the labels' file_name entries are in"
    )
    parser.add_argument(
        "--from",
        dest="finetune_from",
        type=Path,
        help="with --coco: weights to start from (default: the shipped weights)",
    )
    parser.add_argument(
        "--arena-share",
        type=float,
        default=0.5,
        help="with --coco: fraction of each batch rendered by the arena (default 0.5)",
    )
    parser.add_argument(
        "--finetune-lr",
        type=float,
        default=3e-4,
        help="with --coco: peak learning rate (default 3e-4: the weights start good)",
    )
    parser.add_argument(
        "--refiner-from",
        type=Path,
        help="with --coco: refiner weights to fine-tune next (default: the shipped refiner)",
    )
    parser.add_argument(
        "--refiner-out",
        type=Path,
        help=f"with --coco: the fine-tuned refiner (default: {DEFAULT_REFINER_OUT_NAME} beside the labels)",
    )
    parser.add_argument(
        "--skip-refiner", action="store_true", help="with --coco: fine-tune the detector only"
    )


def run(arguments: argparse.Namespace) -> int:
    from fleetsight.common.errors import ConfigError

    from ..model_file import DEFAULT_WEIGHTS_PATH
    from .loop import FinetuneConfig, FineTuner

    if arguments.images is None:
        raise ConfigError("--coco LABELS.json needs --images DIR")
    weights = arguments.finetune_from or DEFAULT_WEIGHTS_PATH
    out = arguments.out or arguments.coco.parent / DEFAULT_OUT_NAME
    config = FinetuneConfig(
        weights=weights,
        labels=arguments.coco,
        images=arguments.images,
        out=out,
        steps=arguments.steps or DEFAULT_STEPS,
        batch=arguments.batch,
        arena_share=arguments.arena_share,
        learning_rate=arguments.finetune_lr,
        seed=arguments.seed,
        threads=arguments.threads,
    )
    print(f"wrote {FineTuner(config).run()}")
    if not arguments.skip_refiner:
        from ..refiner.finetune import RefinerFineTuner
        from ..refiner.model_file import DEFAULT_REFINER_PATH

        refiner_config = FinetuneConfig(
            weights=arguments.refiner_from or DEFAULT_REFINER_PATH,
            labels=arguments.coco,
            images=arguments.images,
            out=arguments.refiner_out or arguments.coco.parent / DEFAULT_REFINER_OUT_NAME,
            steps=config.steps,
            batch=config.batch,
            arena_share=config.arena_share,
            learning_rate=config.learning_rate,
            seed=config.seed,
            threads=config.threads,
        )
        print(f"wrote {RefinerFineTuner(refiner_config).run()}")
    return 0
