"""`fleetsight train detector`: train KeypointNet on arena renders (seeds < 10,000 only)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from fleetsight.cli import CommandRegistry


def _input_size(text: str) -> tuple[int, int]:
    try:
        height, width = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--input must look like 288x384 (height x width), got {text!r}") from None
    return height, width


def register(registry: CommandRegistry) -> None:
    train = registry.noun("train", "detector", help="train the keypoint detector on arena renders")
    train.add_argument("--minutes", type=float, help="time budget (the schedule ends with it)")
    train.add_argument("--steps", type=int, help="step budget (with --minutes: whichever ends first)")
    train.add_argument("--batch", type=int, default=8, help="images per step (default 8)")
    train.add_argument("--input", type=_input_size, default=(288, 384), metavar="HxW",
                       help="network input, multiples of 32 (default 288x384: 640x480 scaled by 0.6, no padding)")
    train.add_argument("--crop", type=_input_size, default=(192, 256), metavar="HxW",
                       help="train on random windows of this size cut from the letterboxed input, at the same "
                            "pixel scale (default 192x256: ~2.2x cheaper steps than whole 288x384 inputs)")
    train.add_argument("--size", choices=["small", "large"], default="small", help="network width preset")
    train.add_argument("--out", type=Path, default=None,
                       help="weights file to write (default: the shipped weights/keypointnet_small.pt)")
    train.add_argument("--resume", type=Path, help="checkpoint to continue from (its step and elapsed time count)")
    train.add_argument("--export-only", action="store_true",
                       help="with --resume: write the weights file from that checkpoint, train nothing")
    train.add_argument("--checkpoint-dir", type=Path, help="default: <out folder>/checkpoints")
    train.add_argument("--checkpoint-every", type=int, default=200, help="steps between checkpoints")
    train.add_argument("--lr", type=float, default=2e-3, help="peak AdamW learning rate")
    train.add_argument("--seed", type=int, default=0, help="seeds torch, numpy and the scene stream")
    train.add_argument("--threads", type=int, default=1,
                       help="torch threads for the training step (default 1: the renderer needs the other core)")
    from .finetune.cli import add_arguments as add_finetune_arguments

    add_finetune_arguments(train)
    train.set_defaults(handler=_train_detector)


def _train_detector(arguments: argparse.Namespace) -> int:
    from fleetsight.common.errors import ConfigError

    if arguments.coco is not None:
        from .finetune.cli import run as fine_tune

        return fine_tune(arguments)

    from .model_file import DEFAULT_WEIGHTS_PATH
    from .train.loop import TrainConfig, Trainer

    config = TrainConfig(out=arguments.out or DEFAULT_WEIGHTS_PATH, steps=arguments.steps, minutes=arguments.minutes,
                         batch=arguments.batch, input_height=arguments.input[0], input_width=arguments.input[1],
                         crop_height=arguments.crop[0], crop_width=arguments.crop[1],
                         size=arguments.size, learning_rate=arguments.lr, seed=arguments.seed,
                         checkpoint_every=arguments.checkpoint_every, checkpoint_dir=arguments.checkpoint_dir,
                         resume=arguments.resume, threads=arguments.threads)
    if arguments.export_only and arguments.resume is None:
        raise ConfigError("--export-only needs --resume CHECKPOINT")
    if arguments.export_only and config.steps is None and config.minutes is None:
        config.steps = 1  # the budget is irrelevant when nothing is trained
    trainer = Trainer(config)
    path = trainer.export() if arguments.export_only else trainer.run()
    print(f"wrote {path}")
    return 0
