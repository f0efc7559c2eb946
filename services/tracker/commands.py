"""`fleetsight eval tracking` and `fleetsight bench tracker`."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from fleetsight.cli import CommandRegistry

TRACKER_CHOICES = ("deepsort", "glomot", "sort", "bytetrack", "ocsort", "sv-bytetrack")


def register(registry: CommandRegistry) -> None:
    tracking = registry.noun(
        "eval", "tracking", help="HOTA/IDF1/MOTA of a tracker on MOTChallenge data, per gap"
    )
    tracking.add_argument(
        "--data", type=Path, help="a MOTChallenge folder: <seq>/seqinfo.ini, gt/gt.txt, det/"
    )
    tracking.add_argument(
        "--det", default="det_noise", metavar="NAME", help="detections det/NAME.txt"
    )
    tracking.add_argument(
        "--split",
        default="all",
        choices=("all", "val-half", "train-half"),
        help="val-half: frames > seqLength // 2 (MOT17 protocol); train-half: the rest",
    )
    tracking.add_argument(
        "--gaps", default="1,2,5,10", help="keep every n-th frame, for each n listed"
    )
    tracking.add_argument(
        "--speedup",
        type=int,
        default=1,
        metavar="K",
        help="play the data K times faster: every K-th frame, renumbered, at the original frame "
        "rate (before --gaps)",
    )
    tracking.add_argument(
        "--tracker", default="deepsort", choices=TRACKER_CHOICES, help="ours or a peer"
    )
    tracking.add_argument(
        "--config", type=Path, help="YAML/JSON overrides of our tracker's benchmark settings"
    )
    tracking.add_argument(
        "--json", type=Path, help="write {tracker, data, det, gaps: {n: metrics}} here"
    )
    tracking.add_argument(
        "--plot", type=Path, help="PNG of HOTA against n (default: beside --json)"
    )
    tracking.add_argument(
        "--arena", action="store_true", help="render arena sequences and run the real chain"
    )
    tracking.add_argument(
        "--seeds", help="arena evaluation seeds, comma-separated (>= 10000; default 10100,10101)"
    )
    tracking.add_argument(
        "--tuning-seeds",
        help="arena seeds below 10000 instead, for choosing parameters "
        "(their figures are not evaluation figures)",
    )
    tracking.add_argument(
        "--arena-frames", type=int, help="frames per arena sequence at 30 fps (default 1000)"
    )
    tracking.add_argument(
        "--scenario",
        default="default",
        choices=("default", "fast", "crowded"),
        help="arena: default (a formation on a figure eight), fast (erratic robots up to 2 m/s, "
        "3 rad/s turns, stops and reversals) or crowded (20 robots up to 1.5 m/s, crossing, "
        "entering and leaving, camera at 2.5 m)",
    )
    tracking.add_argument(
        "--arena-cache",
        type=Path,
        metavar="DIR",
        help="arena: keep each perceived sequence here and reuse it while the perception code, "
        "weights and scene are unchanged (the key covers them)",
    )
    tracking.add_argument("--model", help="arena: detector weights (default: the shipped ones)")
    tracking.add_argument(
        "--ablation",
        nargs="?",
        const="shipped",
        metavar="DIR",
        help="--tracker glomot: evaluate every ablation variant whose weights are in DIR "
        "(glomot_<variant>.npz; default: the shipped ones), one JSON entry per variant",
    )
    tracking.set_defaults(handler=_eval_tracking)

    bench = registry.noun(
        "bench", "tracker", help="ms per tracker update for 10, 50, 200 objects, ours and peers"
    )
    bench.add_argument("--objects", default="10,50,200", help="object counts, comma-separated")
    bench.add_argument("--frames", type=int, default=200, help="timed frames per run")
    bench.add_argument(
        "--trackers", default=",".join(TRACKER_CHOICES), help="trackers, comma-separated"
    )
    bench.add_argument(
        "--json", type=Path, help='write {"runs": [{tracker, objects, median_ms, p90_ms}]}'
    )
    bench.set_defaults(handler=_bench_tracker)
    _register_train_glomot(registry)


def _register_train_glomot(registry: CommandRegistry) -> None:
    train = registry.noun(
        "train", "glomot", help="train GLoMOT's SMPNet on the MOT17 training halves (torch, CPU)"
    )
    train.add_argument(
        "--data",
        type=Path,
        default=Path("../shared/data/mot/MOT17-train"),
        help="MOT17 training sequences; only frames <= seqLength // 2 are read",
    )
    train.add_argument("--out", type=Path, help="weight file (default: the shipped one)")
    train.add_argument("--steps", type=int, default=6000, help="optimiser steps")
    train.add_argument("--minutes", type=float, help="stop after this long (checkpointed)")
    train.add_argument("--batch", type=int, default=16, help="graphs per step")
    train.add_argument("--lr", type=float, default=1.5e-4, help="AdamW learning rate")
    train.add_argument("--seed", type=int, default=0, help="seeds torch and the graph sampler")
    train.add_argument("--threads", type=int, default=1, help="torch threads")
    train.add_argument("--checkpoint-every", type=int, default=250, help="steps per checkpoint")
    train.add_argument(
        "--checkpoint-dir", type=Path, default=Path("glomot_checkpoints"), help="checkpoints here"
    )
    train.add_argument("--resume", action="store_true", help="continue from the newest checkpoint")
    train.add_argument(
        "--config", type=Path, help="YAML/JSON of GlomotSettings the training graphs are built with"
    )
    train.add_argument(
        "--variant",
        metavar="NAME",
        help="train an ablation variant instead of the full model (NM / SMP / PD off, or one "
        "pseudo-depth part: docs/glomot.md, Ablation); its weights go to --out",
    )
    train.add_argument(
        "--arena-seeds",
        help="arena training seeds (< 10000), comma-separated: their truth with perception's "
        "measured noise joins the MOT17 halves (docs/glomot.md, Training)",
    )
    train.add_argument("--arena-frames", type=int, default=1000, help="frames per arena seed")
    train.add_argument(
        "--arena-scenario", default="default", help="arena scenario (as eval tracking --scenario)"
    )
    train.add_argument(
        "--arena-share", type=float, default=0.25, help="fraction of graphs drawn from the arena"
    )
    train.add_argument(
        "--arena-noise",
        type=Path,
        default=Path("glomot_arena_noise.json"),
        help="perception's noise model: read if the file exists, else measured and written",
    )
    train.add_argument(
        "--arena-noise-seed", type=int, default=1, help="training seed the noise is measured on"
    )
    train.add_argument(
        "--arena-noise-frames",
        type=int,
        default=100,
        help="its first frames rendered and perceived",
    )
    train.set_defaults(handler=_train_glomot)


def _train_glomot(arguments: argparse.Namespace) -> int:
    from fleetsight.common.arguments import integer_list

    from .glomot.network import SHIPPED_WEIGHTS
    from .glomot.train.loop import GlomotTrainConfig, GlomotTrainer

    config = GlomotTrainConfig(
        data=arguments.data,
        out=arguments.out or SHIPPED_WEIGHTS,
        steps=arguments.steps,
        minutes=arguments.minutes,
        batch=arguments.batch,
        learning_rate=arguments.lr,
        seed=arguments.seed,
        checkpoint_every=arguments.checkpoint_every,
        checkpoint_dir=arguments.checkpoint_dir,
        resume=arguments.resume,
        threads=arguments.threads,
        variant=arguments.variant,
        arena_seeds=tuple(integer_list(arguments.arena_seeds, "--arena-seeds", minimum=None))
        if arguments.arena_seeds
        else (),
        arena_frames=arguments.arena_frames,
        arena_scenario=arguments.arena_scenario,
        arena_share=arguments.arena_share,
        arena_noise=arguments.arena_noise,
        arena_noise_seed=arguments.arena_noise_seed,
        arena_noise_frames=arguments.arena_noise_frames,
    )
    if arguments.variant is not None and arguments.out is None:
        from fleetsight.common.errors import ConfigError

        raise ConfigError("--variant needs --out (the shipped weights are the full model's)")
    settings = None
    if arguments.config is not None:
        import pydantic

        from fleetsight.common.errors import ConfigError
        from fleetsight.common.settings import describe_validation_error, read_config_file

        from .glomot.settings import GlomotSettings

        try:
            settings = GlomotSettings(**read_config_file(arguments.config))
        except pydantic.ValidationError as error:
            raise ConfigError(
                describe_validation_error(error, f"config file {arguments.config}")
            ) from error
    print(f"wrote {GlomotTrainer(config, settings).run()}")
    return 0


def _eval_tracking(arguments: argparse.Namespace) -> int:
    from .evaluation.cli import run_eval_tracking

    return run_eval_tracking(arguments)


def _bench_tracker(arguments: argparse.Namespace) -> int:
    from .speed import run_bench

    return run_bench(arguments)
