"""Fine-tune a weights file on a lab's own COCO-keypoint labels, mixing in arena renders.

Each step's batch is part labelled images (under the training augmentation: zoom, shift, colour
jitter, crop) and part fresh arena renders (training seeds only, the randomised scenes of
train/scenes.py), so the network learns the lab's floor, light and camera without forgetting the
arena's variety. Same losses and schedule shape as training (AdamW, warm-up, cosine), with a
lower peak learning rate: the weights start good. Writes a new weights file; the input weights
are never modified.
"""

from __future__ import annotations

import shlex
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from fleetsight.common.errors import ConfigError
from fleetsight.robots.registry import load_registry

from ..model_file import load_model_file, save_model_file
from ..model_metadata import ModelMetadata, TrainingRecord
from ..network.layout import anchor_points, check_input_size
from ..train.batches import SequencePool, build_batch
from ..train.loop import Objective, fill_pool, optimise, set_warmup_cosine_rate
from ..train.losses import DetectionLoss
from ..train.scenes import BackgroundRenderer, RenderedFrame
from .coco_labels import LabelledImage, load_coco_keypoints


@dataclass
class FinetuneConfig:
    """arena_share: fraction of each batch drawn from arena renders (0: labelled images only)."""

    weights: Path
    labels: Path
    images: Path
    out: Path
    steps: int = 300
    batch: int = 8
    arena_share: float = 0.5
    learning_rate: float = 3e-4
    warmup_steps: int = 20
    weight_decay: float = 0.01
    crop_height: int = 192
    crop_width: int = 256
    augment: float = 1.0
    seed: int = 0
    threads: int = 1
    command: str = field(
        default_factory=lambda: " ".join(shlex.quote(a) for a in ["fleetsight", *sys.argv[1:]])
    )

    def validate(self) -> None:
        if self.steps < 1 or self.batch < 2:
            raise ConfigError(
                f"fine-tuning needs steps >= 1 and batch >= 2, got {self.steps} and {self.batch}"
            )
        if not 0.0 <= self.arena_share < 1.0:
            raise ConfigError(f"arena share must lie in [0, 1), got {self.arena_share}")
        if self.out.resolve() == self.weights.resolve():
            raise ConfigError(
                f"--out {self.out} would overwrite the weights being fine-tuned; write a new file"
            )
        try:
            check_input_size(self.crop_height, self.crop_width)
        except ValueError as error:
            raise ConfigError(str(error)) from error


def labelled_frame(item: LabelledImage) -> RenderedFrame:
    """A labelled image in the trainer's frame form (boxes xyxy, robot ids 1..M in the image)."""
    robots = item.robots
    boxes = np.array(
        [[*r.bbox_xywh[:2], *(r.bbox_xywh[:2] + r.bbox_xywh[2:])] for r in robots]
    ).reshape(-1, 4)
    return RenderedFrame(
        item.read_bgr(),
        boxes.astype(np.float64),
        np.array([r.class_id for r in robots], np.int64),
        np.arange(1, len(robots) + 1, dtype=np.int64),
        np.array([r.keypoints_px for r in robots]).reshape(len(robots), -1, 2),
        np.array([r.visibility for r in robots], np.int64).reshape(len(robots), -1),
    )


class FineTuner:
    progress_label = "fine-tune detector"
    # Set by _load; the refiner's fine-tuner narrows them.
    network: torch.nn.Module
    metadata: ModelMetadata
    loss: Objective

    def __init__(self, config: FinetuneConfig) -> None:
        config.validate()
        self.config = config
        self.registry = load_registry()
        torch.manual_seed(config.seed)
        torch.set_num_threads(config.threads)
        self._load()
        self.labelled = [
            labelled_frame(item)
            for item in load_coco_keypoints(config.labels, config.images, self.registry)
        ]
        if not any(len(frame.class_ids) for frame in self.labelled):
            raise ConfigError(f"labels {config.labels}: no labelled robots to fine-tune on")
        self.rng = np.random.default_rng(config.seed)
        self.optimizer = torch.optim.AdamW(
            self.network.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay
        )
        self.step = 0
        self.losses: dict[str, float] = {}

    def _load(self) -> None:
        """Set self.network, self.metadata and self.loss (the refiner's fine-tuner sets its own)."""
        self.network, self.metadata = load_model_file(self.config.weights, self.registry)
        anchors, strides = anchor_points(self.config.crop_height, self.config.crop_width)
        self.loss = DetectionLoss(
            self.metadata.network.layout, torch.from_numpy(anchors), torch.from_numpy(strides)
        )

    def run(self) -> Path:
        """Fine-tune for the configured steps; write and return the new weights file."""
        arena_frames = round(self.config.batch * self.config.arena_share)
        renderer = (
            BackgroundRenderer(
                self.config.seed,
                first_sequence=0,
                frames_per_sequence=4,
                class_names=self.registry.class_names,
            )
            if arena_frames
            else None
        )
        pool = SequencePool(20)
        started = time.monotonic()
        try:
            self._train(renderer, pool, arena_frames)
        finally:
            if renderer is not None:
                renderer.close()
        return self._export(time.monotonic() - started)

    def _train(
        self, renderer: BackgroundRenderer | None, pool: SequencePool, arena_frames: int
    ) -> None:
        self.network.train()
        smoothed: dict[str, float] = {}
        with tqdm(
            total=self.config.steps, desc=self.progress_label, unit="step", dynamic_ncols=True
        ) as bar:
            while self.step < self.config.steps:
                self._top_up(renderer, pool)
                self._set_learning_rate()
                terms = self._train_step(pool, arena_frames)
                smoothed = {k: 0.9 * smoothed.get(k, v) + 0.1 * v for k, v in terms.items()}
                self.step += 1
                bar.set_postfix(**{k: f"{v:.3f}" for k, v in smoothed.items()}, refresh=False)
                bar.update(1)
        self.losses = smoothed

    def _top_up(self, renderer: BackgroundRenderer | None, pool: SequencePool) -> None:
        if renderer is not None:
            fill_pool(renderer, pool, minimum=1)

    def _train_step(self, pool: SequencePool, arena_frames: int) -> dict[str, float]:
        labelled_count = self.config.batch - (arena_frames if len(pool) else 0)
        chosen = self.rng.choice(
            len(self.labelled), size=labelled_count, replace=len(self.labelled) < labelled_count
        )
        # Distinct slots: two labelled images share no robot identities, so no identity positives
        # between them.
        picked = [(slot, self.labelled[int(i)]) for slot, i in enumerate(chosen)]
        if len(pool):
            picked += [
                (labelled_count + slot, frame)
                for slot, frame in pool.sample(
                    self.rng, sequences=max(1, arena_frames // 2), frames=2
                )
            ]
        return self._optimise(*self._loss(picked))

    def _loss(
        self, picked: list[tuple[int, RenderedFrame]]
    ) -> tuple[torch.Tensor, dict[str, float]]:
        batch = build_batch(
            self.rng,
            picked,
            (self.metadata.input_height, self.metadata.input_width),
            self.config.augment,
            (self.config.crop_height, self.config.crop_width),
        )
        return self.loss(self.network(batch.images), batch)

    def _optimise(self, total: torch.Tensor, terms: dict[str, float]) -> dict[str, float]:
        return optimise(self.optimizer, self.network, total, terms)

    def _set_learning_rate(self) -> None:
        set_warmup_cosine_rate(
            self.optimizer,
            self.config.learning_rate,
            self.step,
            self.config.warmup_steps,
            self.step / self.config.steps,
        )

    def _export(self, wall_s: float) -> Path:
        previous = self.metadata.training
        record = TrainingRecord(
            command=self.config.command,
            seed=self.config.seed,
            steps=previous.steps + self.step,
            wall_s=round(previous.wall_s + wall_s, 1),
            final_losses={k: round(v, 4) for k, v in self.losses.items()},
        )
        return self._save(self.metadata.model_copy(update={"training": record}))

    def _save(self, metadata: ModelMetadata) -> Path:
        return save_model_file(self.config.out, self.network.eval(), metadata)
