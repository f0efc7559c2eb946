"""`fleetsight train detector` / `train refiner`: train KeypointNet and the keypoint refiner on
arena renders (seeds < 10,000 only); `train detector --coco LABELS.json --images DIR` fine-tunes
both on a lab's own labels instead."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from .train.settings import SCENE_MIXES

if TYPE_CHECKING:
    from fleetsight.cli import CommandRegistry

    from .train.loop import TrainConfig


# `train detector --coco`: fine-tuning's step budget and output files (beside the labels).
DEFAULT_STEPS = 300
DEFAULT_OUT_NAME = "keypointnet_finetuned.pt"
DEFAULT_REFINER_OUT_NAME = "keypoint_refiner_finetuned.pt"


def _input_size(text: str) -> tuple[int, int]:
    try:
        height, width = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--input must look like 288x384 (height x width), got {text!r}"
        ) from None
    return height, width


def _add_budget_arguments(
    train: argparse.ArgumentParser, weights_name: str, checkpoint_folder: str
) -> None:
    """The flags of every training command: budget, output, checkpoints, schedule, seed, threads."""
    train.add_argument("--minutes", type=float, help="time budget (the schedule ends with it)")
    train.add_argument(
        "--steps", type=int, help="step budget (with --minutes: whichever ends first)"
    )
    train.add_argument(
        "--out",
        type=Path,
        default=None,
        help=f"weights file to write (default: the shipped weights/{weights_name})",
    )
    train.add_argument(
        "--resume", type=Path, help="checkpoint to continue from (its step and elapsed time count)"
    )
    train.add_argument(
        "--export-only",
        action="store_true",
        help="with --resume: write the weights file from that checkpoint, train nothing",
    )
    train.add_argument(
        "--checkpoint-dir", type=Path, help=f"default: <out folder>/{checkpoint_folder}"
    )
    train.add_argument(
        "--checkpoint-every", type=int, default=200, help="steps between checkpoints"
    )
    train.add_argument("--lr", type=float, default=2e-3, help="peak AdamW learning rate")
    train.add_argument(
        "--seed", type=int, default=0, help="seeds torch, numpy and the scene stream"
    )
    train.add_argument(
        "--threads",
        type=int,
        default=1,
        help="torch threads for the training step (default 1: the renderer needs the other core)",
    )
    train.add_argument(
        "--scenes",
        choices=list(SCENE_MIXES),
        default="default",
        help="camera heights of the renders: default 0.5-2.5 m; close: half at 0.4-0.9 m (robots "
        "close to the camera and cut by the frame border; the refiner also keeps 40 %% of the "
        "whole robots' crops)",
    )


def register(registry: CommandRegistry) -> None:
    train = registry.noun("train", "detector", help="train the keypoint detector on arena renders")
    _add_budget_arguments(train, "keypointnet_small.pt", "checkpoints")
    train.add_argument("--batch", type=int, default=8, help="images per step (default 8)")
    train.add_argument(
        "--input",
        type=_input_size,
        default=(288, 384),
        metavar="HxW",
        help="network input, multiples of 32 (default 288x384: 640x480 scaled by 0.6, no padding)",
    )
    train.add_argument(
        "--crop",
        type=_input_size,
        default=(192, 256),
        metavar="HxW",
        help="train on random windows of this size cut from the letterboxed input, at the same "
        "pixel scale (default 192x256: cheaper steps than whole 288x384 inputs; docs/detector.md)",
    )
    train.add_argument(
        "--size", choices=["small", "large"], default="small", help="network width preset"
    )
    _add_finetune_arguments(train)
    train.set_defaults(handler=_train_detector)
    _register_refiner(registry)


def _add_refiner_from(train: argparse.ArgumentParser) -> None:
    train.add_argument(
        "--from",
        dest="finetune_from",
        type=Path,
        help="fine-tune: start from these refiner weights (fresh optimiser and schedule; "
        "--lr 3e-4 suits weights that start good)",
    )


def _register_refiner(registry: CommandRegistry) -> None:
    train = registry.noun(
        "train", "refiner", help="train the top-down keypoint refiner on crops of arena renders"
    )
    _add_budget_arguments(train, "keypoint_refiner.pt", "refiner_checkpoints")
    train.add_argument("--batch", type=int, default=64, help="robot crops per step (default 64)")
    train.add_argument(
        "--crop-size",
        type=int,
        default=96,
        help="crop side in pixels, a multiple of 16 (default 96)",
    )
    _add_refiner_from(train)
    train.set_defaults(handler=_train_refiner)


def _train_refiner(arguments: argparse.Namespace) -> int:
    from .refiner.metadata import DEFAULT_REFINER_PATH
    from .train.loop import TrainConfig
    from .train.refiner import RefinerTrainer

    out = arguments.out or DEFAULT_REFINER_PATH
    config = TrainConfig(
        out=out,
        steps=arguments.steps,
        minutes=arguments.minutes,
        batch=arguments.batch,
        learning_rate=arguments.lr,
        seed=arguments.seed,
        checkpoint_every=arguments.checkpoint_every,
        checkpoint_dir=arguments.checkpoint_dir or out.parent / "refiner_checkpoints",
        resume=arguments.resume,
        init_from=arguments.finetune_from,
        scenes=arguments.scenes,
        threads=arguments.threads,
    )
    _check_export_only(arguments, config)
    trainer = RefinerTrainer(config, crop_size=arguments.crop_size)
    print(f"wrote {trainer.export() if arguments.export_only else trainer.run()}")
    return 0


def _check_export_only(arguments: argparse.Namespace, config: TrainConfig) -> None:
    from fleetsight.common.errors import ConfigError

    if arguments.export_only and arguments.resume is None:
        raise ConfigError("--export-only needs --resume CHECKPOINT")
    if arguments.export_only and config.steps is None and config.minutes is None:
        config.steps = 1  # the budget is irrelevant when nothing is trained


def _add_finetune_arguments(parser: argparse.ArgumentParser) -> None:
    """The fine-tuning flags of `train detector --coco LABELS.json --images DIR`."""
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
        help="weights to start from: with --coco the labels' fine-tune (default: the shipped "
        "weights); without, a fine-tune on arena renders (fresh optimiser and schedule)",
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
        help=f"with --coco: the fine-tuned refiner (default: {DEFAULT_REFINER_OUT_NAME} beside "
        "the labels)",
    )
    parser.add_argument(
        "--skip-refiner", action="store_true", help="with --coco: fine-tune the detector only"
    )


def _fine_tune(arguments: argparse.Namespace) -> int:
    """`train detector --coco`: the detector first, then the keypoint refiner on crops of the same
    labels (unless --skip-refiner), with the train command's own --steps, --batch, --out, --seed
    and --threads."""
    from fleetsight.common.errors import ConfigError

    from .finetune.loop import FinetuneConfig, FineTuner
    from .model_metadata import DEFAULT_WEIGHTS_PATH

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
        from .finetune.refiner import RefinerFineTuner
        from .refiner.metadata import DEFAULT_REFINER_PATH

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


def _train_detector(arguments: argparse.Namespace) -> int:
    if arguments.coco is not None:
        return _fine_tune(arguments)

    from .model_metadata import DEFAULT_WEIGHTS_PATH
    from .train.loop import TrainConfig, Trainer

    config = TrainConfig(
        out=arguments.out or DEFAULT_WEIGHTS_PATH,
        steps=arguments.steps,
        minutes=arguments.minutes,
        batch=arguments.batch,
        input_height=arguments.input[0],
        input_width=arguments.input[1],
        crop_height=arguments.crop[0],
        crop_width=arguments.crop[1],
        size=arguments.size,
        learning_rate=arguments.lr,
        seed=arguments.seed,
        checkpoint_every=arguments.checkpoint_every,
        checkpoint_dir=arguments.checkpoint_dir,
        resume=arguments.resume,
        init_from=arguments.finetune_from,
        scenes=arguments.scenes,
        threads=arguments.threads,
    )
    _check_export_only(arguments, config)
    trainer = Trainer(config)
    path = trainer.export() if arguments.export_only else trainer.run()
    print(f"wrote {path}")
    return 0
