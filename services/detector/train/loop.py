"""The training loop: AdamW, linear warm-up then cosine decay, time or step budget, checkpoints,
resume.

The schedule runs on `progress` in [0, 1] — the larger of steps done / --steps and time spent /
--minutes — so a time-budgeted run still ends its cosine at the end of its budget.
"""

from __future__ import annotations

import math
import pickle
import random
import shlex
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from fleetsight.common.errors import ConfigError
from fleetsight.common.settings import StrictModel
from fleetsight.robots.registry import load_registry

from ..model_file import load_model_file, save_model_file
from ..model_metadata import TrainingRecord, metadata_for_registry
from ..network.layout import anchor_points, check_input_size
from ..network.model import KeypointNet
from ..network.spec import PRESETS, NetworkSpec
from .batches import SequencePool, build_batch
from .losses import DetectionLoss
from .scenes import BackgroundRenderer
from .settings import SCENE_MIXES


@dataclass
class TrainConfig:
    out: Path
    steps: int | None = None
    minutes: float | None = None
    batch: int = 8
    sequences_per_batch: int = 4
    input_height: int = 288
    input_width: int = 384
    crop_height: int = 192
    crop_width: int = 256
    size: str = "small"
    learning_rate: float = 2e-3
    weight_decay: float = 0.01
    warmup_steps: int = 100
    seed: int = 0
    checkpoint_every: int = 200
    checkpoint_dir: Path | None = None
    resume: Path | None = None
    init_from: Path | None = None
    """Fine-tune: start from this weights file's network (a fresh optimiser and schedule; its
    training record's steps and time are added to this run's)."""
    scenes: str = "default"
    """Camera-height mix of the rendered sequences (train/scenes.py SCENE_MIXES)."""
    threads: int = 1
    augment: float = 1.0
    pool_capacity: int = 40
    frames_per_sequence: int = 6
    command: str = field(
        default_factory=lambda: " ".join(shlex.quote(a) for a in ["fleetsight", *sys.argv[1:]])
    )

    def validate(self) -> None:
        if self.steps is None and self.minutes is None:
            raise ConfigError("give a budget: --steps and/or --minutes")
        if self.size not in PRESETS:
            raise ConfigError(f"unknown network size {self.size!r}; known: {sorted(PRESETS)}")
        try:
            check_input_size(self.input_height, self.input_width)
            check_input_size(self.crop_height, self.crop_width)
            if self.crop_height > self.input_height or self.crop_width > self.input_width:
                raise ValueError(
                    f"crop {self.crop_height}x{self.crop_width} is larger than the input"
                )
        except ValueError as error:
            raise ConfigError(str(error)) from error
        if self.batch < 2 or self.sequences_per_batch < 1:
            raise ConfigError("--batch must be >= 2 and sequences per batch >= 1")
        if self.scenes not in SCENE_MIXES:
            raise ConfigError(f"unknown --scenes {self.scenes!r}; known: {list(SCENE_MIXES)}")
        if self.init_from is not None and self.out.resolve() == self.init_from.resolve():
            raise ConfigError(
                f"--out {self.out} would overwrite the weights being fine-tuned; write a new file"
            )


def optimise(
    optimizer: torch.optim.Optimizer,
    network: torch.nn.Module,
    total: torch.Tensor,
    terms: dict[str, float],
) -> dict[str, float]:
    """One step on `total` with gradients clipped at norm 10; returns `terms` plus "total"."""
    optimizer.zero_grad(set_to_none=True)
    torch.autograd.backward(total)
    torch.nn.utils.clip_grad_norm_(network.parameters(), 10.0)
    optimizer.step()
    terms["total"] = float(total.detach())
    return terms


def set_warmup_cosine_rate(
    optimizer: torch.optim.Optimizer, peak: float, step: int, warmup_steps: int, progress: float
) -> None:
    """Linear warm-up over `warmup_steps`, then cosine from `peak` to 5 % of it as progress goes 0
    -> 1."""
    warmup = min(1.0, (step + 1) / warmup_steps)
    cosine = 0.5 * (1.0 + math.cos(math.pi * min(progress, 1.0)))
    for group in optimizer.param_groups:
        group["lr"] = peak * warmup * (0.05 + 0.95 * cosine)


def fill_pool(renderer: BackgroundRenderer, pool: SequencePool, minimum: int) -> None:
    """Block until the pool holds `minimum` sequences, then take whatever else is ready."""
    while len(pool) < minimum:
        sequence = renderer.get(block=True)
        if sequence is not None:  # a blocking get raises instead
            pool.add(sequence)
    while (sequence := renderer.get(block=False)) is not None:
        pool.add(sequence)


Objective = Callable[[Any, Any], tuple[torch.Tensor, dict[str, float]]]
"""A training loss: (network output, batch) -> (total, its terms as floats)."""


class Trainer:
    progress_label = "train detector"
    # Set by _build; a subclass training another network narrows them.
    spec: StrictModel
    network: torch.nn.Module
    loss: Objective

    def __init__(self, config: TrainConfig) -> None:
        config.validate()
        self.config = config
        self.registry = load_registry()
        self._seed_everything(config.seed)
        torch.set_num_threads(config.threads)
        self._build()
        self.optimizer = torch.optim.AdamW(
            self.network.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay
        )
        self.step, self.elapsed_s = 0, 0.0
        self.losses: dict[str, float] = {}
        self.checkpoint_dir = config.checkpoint_dir or config.out.parent / "checkpoints"
        self.initial_record: TrainingRecord | None = None
        if config.init_from is not None:
            self.initial_record = self._load_initial_weights(config.init_from)
        if config.resume is not None:
            self._load_checkpoint(config.resume)
        self.rng = np.random.default_rng([config.seed, self.step])

    def _build(self) -> None:
        """Set self.spec, self.network and self.loss (subclasses train other networks)."""
        spec = NetworkSpec(
            num_classes=len(self.registry), num_keypoints=22, **PRESETS[self.config.size]
        )
        self.spec, self.network = spec, KeypointNet(spec)
        anchors, strides = anchor_points(self.config.crop_height, self.config.crop_width)
        self.loss = DetectionLoss(spec.layout, torch.from_numpy(anchors), torch.from_numpy(strides))

    def _load_initial_weights(self, path: Path) -> TrainingRecord:
        """Copy a weights file's network into self.network (same spec); returns its record."""
        network, metadata = load_model_file(path, self.registry)
        if metadata.network != self.spec:
            raise ConfigError(
                f"--from {path} holds network {metadata.network.model_dump()}, this run builds "
                f"{self.spec.model_dump()} (pass the matching --size)"
            )
        self.network.load_state_dict(network.state_dict())
        return metadata.training

    def run(self) -> Path:
        """Train until the budget is spent; write the weights file; return its path."""
        renderer = BackgroundRenderer(
            self.config.seed,
            first_sequence=self.step,
            class_names=self.registry.class_names,
            frames_per_sequence=self.config.frames_per_sequence,
            mix=self.config.scenes,
        )
        pool = SequencePool(self.config.pool_capacity)
        try:
            fill_pool(renderer, pool, minimum=self.config.sequences_per_batch)
            self._train(renderer, pool)
        finally:
            renderer.close()
        self.save_checkpoint()
        return self._export()

    def _train(self, renderer: BackgroundRenderer, pool: SequencePool) -> None:
        self.network.train()
        bar = tqdm(
            total=1000,
            desc=self.progress_label,
            unit="‰",
            dynamic_ncols=True,
            initial=int(1000 * self._progress()),
        )
        started = time.monotonic() - self.elapsed_s
        smoothed: dict[str, float] = {}
        while self._progress() < 1.0:
            fill_pool(renderer, pool, minimum=0)
            self._set_learning_rate()
            terms = self._train_step(pool)
            smoothed = {k: 0.95 * smoothed.get(k, v) + 0.05 * v for k, v in terms.items()}
            self.step += 1
            self.elapsed_s = time.monotonic() - started
            self.losses = smoothed
            bar.n = int(1000 * min(self._progress(), 1.0))
            bar.set_postfix(
                step=self.step, **{k: f"{v:.3f}" for k, v in smoothed.items()}, refresh=False
            )
            bar.update(0)
            if self.step % self.config.checkpoint_every == 0:
                self.save_checkpoint()
        bar.close()

    def _train_step(self, pool: SequencePool) -> dict[str, float]:
        frames = max(1, self.config.batch // self.config.sequences_per_batch)
        picked = pool.sample(self.rng, self.config.sequences_per_batch, frames)
        batch = build_batch(
            self.rng,
            picked,
            (self.config.input_height, self.config.input_width),
            self.config.augment,
            (self.config.crop_height, self.config.crop_width),
        )
        total, terms = self.loss(self.network(batch.images), batch)
        return self._optimise(total, terms)

    def _optimise(self, total: torch.Tensor, terms: dict[str, float]) -> dict[str, float]:
        return optimise(self.optimizer, self.network, total, terms)

    def _progress(self) -> float:
        fractions = []
        if self.config.steps:
            fractions.append(self.step / self.config.steps)
        if self.config.minutes:
            fractions.append(self.elapsed_s / (60.0 * self.config.minutes))
        return max(fractions)

    def _set_learning_rate(self) -> None:
        set_warmup_cosine_rate(
            self.optimizer,
            self.config.learning_rate,
            self.step,
            self.config.warmup_steps,
            self._progress(),
        )

    @staticmethod
    def _seed_everything(seed: int) -> None:
        random.seed(seed)
        np.random.seed(seed)
        torch.manual_seed(seed)

    def _checkpoint_path(self) -> Path:
        return self.checkpoint_dir / "last.pt"

    def save_checkpoint(self) -> None:
        self.checkpoint_dir.mkdir(parents=True, exist_ok=True)
        state = {
            "network": self.network.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "step": self.step,
            "elapsed_s": self.elapsed_s,
            "spec": self.spec.model_dump(mode="json"),
            "losses": self.losses,
            "config": {k: str(v) for k, v in asdict(self.config).items()},
        }
        temporary = self._checkpoint_path().with_suffix(".partial")
        torch.save(state, temporary)
        temporary.replace(self._checkpoint_path())

    def _load_checkpoint(self, path: Path) -> None:
        try:
            state = torch.load(path, map_location="cpu", weights_only=True)
            if type(self.spec).model_validate(state["spec"]) != self.spec:
                raise ConfigError(
                    f"checkpoint {path} is for network {state['spec']}, this run builds "
                    f"{self.spec.model_dump()}"
                )
            self.network.load_state_dict(state["network"])
            self.optimizer.load_state_dict(state["optimizer"])
        except KeyError as error:
            raise ConfigError(
                f"cannot resume from {path}: not a training checkpoint (no {error} entry)"
            ) from error
        except (OSError, RuntimeError, pickle.UnpicklingError) as error:
            raise ConfigError(f"cannot resume from {path}: {error}") from error
        self.step, self.elapsed_s, self.losses = (
            int(state["step"]),
            float(state["elapsed_s"]),
            dict(state["losses"]),
        )

    def export(self) -> Path:
        """Write the weights file from the current (e.g. just resumed) state without training."""
        return self._export()

    def _record(self) -> TrainingRecord:
        """How the weights being written were made: the file's training record (a fine-tune adds
        the steps and time of the weights it started from)."""
        before = self.initial_record
        return TrainingRecord(
            command=self.config.command,
            seed=self.config.seed,
            steps=self.step + (before.steps if before else 0),
            wall_s=round(self.elapsed_s + (before.wall_s if before else 0.0), 1),
            final_losses={k: round(v, 4) for k, v in self.losses.items()},
        )

    def _export(self) -> Path:
        record = self._record()
        assert isinstance(self.spec, NetworkSpec)  # a trainer of another network has its _export
        metadata = metadata_for_registry(
            self.registry, self.config.input_height, self.config.input_width, self.spec, record
        )
        return save_model_file(self.config.out, self.network.eval(), metadata)
