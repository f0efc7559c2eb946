"""`fleetsight train refiner`: the detector's training loop (budget, schedule, checkpoints, resume)
over crops of rendered robots instead of whole frames."""

from __future__ import annotations

from pathlib import Path

from fleetsight.common.errors import ConfigError
from fleetsight.robots.mirror import mirror_index

from ..model_metadata import TrainingRecord
from ..refiner.metadata import refiner_metadata
from ..refiner.model_file import load_refiner_file, save_refiner_file
from ..refiner.network import RefinerNet
from ..refiner.spec import RefinerSpec
from .batches import SequencePool
from .loop import TrainConfig, Trainer
from .refiner_crops import CropSample, frame_crops, stack_crops
from .refiner_loss import RefinerLoss

WHOLE_ROBOT_SHARE = {"default": 1.0, "close": 0.4}
"""Per scene mix: the probability a crop of a robot wholly inside the image is kept (`close`
fine-tunes on robots cut by the frame border: docs/detector.md)."""


class RefinerTrainer(Trainer):
    """`config.batch` counts crops per step; `crop_size` is the refiner's input side."""

    progress_label = "train refiner"
    spec: RefinerSpec
    network: RefinerNet
    loss: RefinerLoss

    def __init__(self, config: TrainConfig, crop_size: int = 96) -> None:
        self.crop_size = crop_size
        super().__init__(config)

    def _build(self) -> None:
        self.spec = RefinerSpec(
            num_classes=len(self.registry), num_keypoints=22, crop_size=self.crop_size
        )
        self.network = RefinerNet(self.spec)
        self.loss = RefinerLoss()
        self.flip = mirror_index(self.registry)

    def _train_step(self, pool: SequencePool) -> dict[str, float]:
        samples: list[CropSample] = []
        while len(samples) < self.config.batch:
            for _, frame in pool.sample(self.rng, 1, 1):
                samples.extend(
                    frame_crops(
                        self.rng,
                        frame,
                        self.spec.crop_size,
                        self.spec.expand,
                        self.flip,
                        self.config.augment,
                        WHOLE_ROBOT_SHARE[self.config.scenes],
                    )
                )
        batch = stack_crops(samples[: self.config.batch])
        total, terms = self.loss(self.network(batch.crops), batch)
        return self._optimise(total, terms)

    def _load_initial_weights(self, path: Path) -> TrainingRecord:
        network, metadata = load_refiner_file(path, self.registry)
        if metadata.network != self.spec:
            raise ConfigError(
                f"--from {path} holds refiner {metadata.network.model_dump()}, this run builds "
                f"{self.spec.model_dump()} (pass the matching --crop-size)"
            )
        self.network.load_state_dict(network.state_dict())
        return metadata.training

    def _export(self) -> Path:
        record = self._record()
        return save_refiner_file(
            self.config.out, self.network.eval(), refiner_metadata(self.registry, self.spec, record)
        )
