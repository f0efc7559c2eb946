"""Fine-tune the keypoint refiner on a lab's own COCO-keypoint labels, mixing in arena renders.

The detector's fine-tuner (finetune/loop.py) with crops: each step cuts robot crops (jittered
boxes, mirror, colour) from the picked labelled images and arena frames, so the refiner learns the
lab's robots, floor and light as seen through its camera without forgetting the arena's variety.
"""

from __future__ import annotations

from pathlib import Path

import torch

from fleetsight.robots.mirror import mirror_index

from ..refiner.metadata import RefinerMetadata
from ..refiner.model_file import load_refiner_file, save_refiner_file
from ..refiner.network import RefinerNet
from ..train.refiner_crops import CropSample, frame_crops, stack_crops
from ..train.refiner_loss import RefinerLoss
from ..train.scenes import RenderedFrame
from .loop import FineTuner

CROPS_PER_FRAME_LIMIT = 16


class RefinerFineTuner(FineTuner):
    """`config.batch` counts frames per step (their crops, up to 16 each, make the batch)."""

    progress_label = "fine-tune refiner"
    network: RefinerNet
    metadata: RefinerMetadata  # type: ignore[assignment]  # its own file's metadata
    loss: RefinerLoss

    def _load(self) -> None:
        self.network, self.metadata = load_refiner_file(self.config.weights, self.registry)
        self.loss = RefinerLoss()
        self.flip = mirror_index(self.registry)

    def _loss(
        self, picked: list[tuple[int, RenderedFrame]]
    ) -> tuple[torch.Tensor, dict[str, float]]:
        spec = self.metadata.network
        samples: list[CropSample] = []
        for _, frame in picked:
            samples += frame_crops(
                self.rng, frame, spec.crop_size, spec.expand, self.flip, self.config.augment
            )[:CROPS_PER_FRAME_LIMIT]
        if not samples:
            # A zero loss still tied to the weights, so the optimiser step runs as usual.
            zero = torch.stack([p.sum() for p in self.network.parameters()]).sum() * 0.0
            return zero, {"heatmap": 0.0}
        batch = stack_crops(samples)
        return self.loss(self.network(batch.crops), batch)

    def _save(self, metadata: RefinerMetadata) -> Path:  # type: ignore[override]
        return save_refiner_file(self.config.out, self.network.eval(), metadata)
