"""`fleetsight train detector` / `train refiner`: train KeypointNet and the keypoint refiner on arena
renders (seeds < 10,000 only)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from fleetsight.cli import CommandRegistry

    from .train.loop import TrainConfig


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
    """The flags every training command shares: budget, output, checkpoints, schedule, seed, threads."""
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
        "pixel scale (default 192x256: ~2.2x cheaper steps than whole 288x384 inputs)",
    )
    train.add_argument(
        "--size", choices=["small", "large"], default="small", help="network width preset"
    )
    from .finetune.cli import add_arguments as add_finetune_arguments

    add_finetune_arguments(train)
    train.set_defaults(handler=_train_detector)
    _register_refiner(registry)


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
    train.set_defaults(handler=_train_refiner)


def _train_refiner(arguments: argparse.Namespace) -> int:
    from .refiner.model_file import DEFAULT_REFINER_PATH
    from .refiner.train import RefinerTrainer
    from .train.loop import TrainConfig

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


def _train_detector(arguments: argparse.Namespace) -> int:
    if arguments.coco is not None:
        from .finetune.cli import run as fine_tune

        return fine_tune(arguments)

    from .model_file import DEFAULT_WEIGHTS_PATH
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
        threads=arguments.threads,
    )
    _check_export_only(arguments, config)
    trainer = Trainer(config)
    path = trainer.export() if arguments.export_only else trainer.run()
    print(f"wrote {path}")
    return 0
