"""`fleetsight train glomot`: AdamW on sampled frame-pair graphs, checkpoints, resume, export.

Each step draws `batch` graphs (a sequence by its length, a gap in 1..10, a keyframe pair) from
the MOT17 training halves, pads them into one batch and takes one AdamW step (lr 1.5e-4) on the
focal + temporal-consistency loss. A checkpoint (model, optimiser, step, sampler state) is written
every checkpoint_every steps and at the end; --resume continues from the newest. The result is
exported to the numpy weight file with its metadata (feature layout, architecture, training
record).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from fleetsight.common.errors import ConfigError

from ..ablation import variant
from ..features import FEATURES
from ..network import SHIPPED_WEIGHTS, EdgeGraph
from ..settings import GlomotSettings
from .arena_data import NoiseModel, arena_training_sequence, measure_noise
from .data import Graph, TrainingSequence, collate, load_training_halves, sample_graph
from .model import LAMBDA_APP, LAMBDA_DEPTH, LAMBDA_FEET, TorchSMPNet, losses

DEFAULT_DATA = Path("../shared/data/mot/MOT17-train")


@dataclass(frozen=True)
class Batch:
    edges: EdgeGraph
    label: torch.Tensor
    gap: torch.Tensor


@dataclass(frozen=True)
class GlomotTrainConfig:
    data: Path = DEFAULT_DATA
    out: Path = SHIPPED_WEIGHTS
    steps: int = 3000
    minutes: float | None = None
    batch: int = 16
    learning_rate: float = 1.5e-4
    seed: int = 0
    checkpoint_every: int = 200
    checkpoint_dir: Path = Path("glomot_checkpoints")
    resume: bool = False
    threads: int = 1
    max_gap: int = 10
    progress: bool = True
    variant: str | None = None  # an ablation variant (glomot/ablation.py); None: the full model
    # Arena training seeds (< 10000 only) whose truth, with perception's measured noise
    # (arena_data.py), joins the MOT17 halves; arena_share of the graphs are drawn from them.
    arena_seeds: tuple[int, ...] = ()
    arena_frames: int = 1000
    arena_scenario: str = "default"
    arena_share: float = 0.25
    arena_noise: Path = Path("glomot_arena_noise.json")  # read if there, else measured + written
    arena_noise_seed: int = 1
    arena_noise_frames: int = 100


class GlomotTrainer:
    def __init__(self, config: GlomotTrainConfig, settings: GlomotSettings | None = None) -> None:
        if "MOT15" in str(config.data) or "val" in config.data.name.lower():
            raise ConfigError(f"{config.data}: GLoMOT trains on MOT17 training halves only")
        if config.arena_seeds and not 0 < config.arena_share < 1:
            raise ConfigError(f"--arena-share must lie in (0, 1), got {config.arena_share}")
        if config.arena_seeds:
            _check_arena(config)  # before any work: evaluation seeds are refused
        self.config = config
        self.variant = None if config.variant is None else variant(config.variant)
        self.settings = settings or GlomotSettings()
        if self.variant is not None:
            self.settings = self.variant.settings(self.settings)
        torch.set_num_threads(config.threads)
        torch.manual_seed(config.seed)
        self.rng = np.random.default_rng(config.seed)
        self.sequences: list[TrainingSequence] = load_training_halves(config.data, self.settings)
        self.noise: NoiseModel | None = None
        arena = self._arena_sequences()
        self.weights = _sampling_weights(self.sequences, arena, config.arena_share)
        self.sequences += arena
        self.model = TorchSMPNet(None if self.variant is None else self.variant.architecture())
        self.optimiser = torch.optim.AdamW(self.model.parameters(), lr=config.learning_rate)
        self.step = 0
        self.elapsed_s = 0.0
        self.history: list[dict[str, float]] = []

    def _arena_sequences(self) -> list[TrainingSequence]:
        c = self.config
        if not c.arena_seeds:
            return []
        if c.arena_noise.is_file():
            self.noise = NoiseModel.load(c.arena_noise)
        else:
            self.noise = measure_noise(c.arena_noise_seed, c.arena_noise_frames, c.arena_scenario)
            self.noise.save(c.arena_noise)
        return [
            arena_training_sequence(
                seed, c.arena_frames, self.noise, self.settings, c.arena_scenario
            )
            for seed in c.arena_seeds
        ]

    def sample_batch(self) -> Batch:
        """`batch` graphs as one: the edges (torch), labels (E,) and gaps (E,)."""
        graphs: list[Graph] = []
        while len(graphs) < self.config.batch:
            index = int(self.rng.choice(len(self.sequences), p=self.weights))
            graph = sample_graph(
                self.sequences[index], self.rng, self.settings, self.config.max_gap
            )
            if graph is not None:
                graphs.append(graph)
        edges, label, gap = collate(graphs)
        as_torch = EdgeGraph(
            x=torch.from_numpy(edges.x),
            context=torch.from_numpy(edges.context),
            dt_s=torch.from_numpy(edges.dt_s),
            source=torch.from_numpy(edges.source),
            detection=torch.from_numpy(edges.detection),
            sources=edges.sources,
            detections=edges.detections,
        )
        return Batch(as_torch, torch.from_numpy(label), torch.from_numpy(gap))

    def batch_losses(self, batch: Batch) -> dict[str, torch.Tensor]:
        logits, weights = self.model(batch.edges)
        return losses(logits, weights, batch.edges, batch.label, batch.gap)

    def train_step(self) -> dict[str, float]:
        terms = self.batch_losses(self.sample_batch())
        self.optimiser.zero_grad()
        terms["total"].backward()
        self.optimiser.step()
        self.step += 1
        return {k: float(v.detach()) for k, v in terms.items()}

    def run(self) -> Path:
        c = self.config
        if c.resume:
            self._resume()
        started = time.monotonic() - self.elapsed_s
        bar = tqdm(total=c.steps, initial=self.step, desc="train glomot", disable=not c.progress)
        running: dict[str, float] = {}
        while self.step < c.steps:
            if c.minutes is not None and time.monotonic() - started > 60 * c.minutes:
                break
            terms = self.train_step()
            running = {k: 0.98 * running.get(k, v) + 0.02 * v for k, v in terms.items()}
            bar.update()
            bar.set_postfix(loss=f"{running['total']:.4f}", cls=f"{running['cls']:.4f}")
            if self.step % 50 == 0:
                self.history.append(
                    {"step": self.step, **{k: round(v, 5) for k, v in running.items()}}
                )
            if self.step % c.checkpoint_every == 0:
                self.elapsed_s = time.monotonic() - started
                self._checkpoint()
                self.export()
        bar.close()
        self.elapsed_s = time.monotonic() - started
        self._checkpoint()
        return self.export()

    def export(self) -> Path:
        metadata: dict[str, Any] = {
            "trained": True,
            "data": str(self.config.data),
            "sequences": [s.name for s in self.sequences],
            "split": "train-half (frames <= seqLength // 2)",
            "detections": "det_noise, score >= 0.5, identities by IoU >= 0.5 to gt",
            "steps": self.step,
            "batch": self.config.batch,
            "learning_rate": self.config.learning_rate,
            "seed": self.config.seed,
            "max_gap": self.config.max_gap,
            "lambdas": [LAMBDA_APP, LAMBDA_DEPTH, LAMBDA_FEET],
            "train_seconds": round(self.elapsed_s, 1),
            "loss_history": self.history[-40:],
            "settings": json.loads(self.settings.model_dump_json()),
            "features": list(FEATURES),
        }
        if self.variant is not None:
            metadata.update(self.variant.describe())
        if self.noise is not None:
            metadata["arena"] = {
                "seeds": list(self.config.arena_seeds),
                "frames": self.config.arena_frames,
                "scenario": self.config.arena_scenario,
                "share": self.config.arena_share,
                "noise": {
                    "seed": self.noise.seed,
                    "frames": self.noise.frames,
                    "miss_rate": self.noise.miss_rate,
                    "false_positives_per_frame": round(self.noise.false_positives_per_frame, 4),
                    "error_std_m": float(np.std(self.noise.errors_m)) if self.noise.errors_m else 0,
                },
            }
        self.model.export(self.config.out, metadata)
        return self.config.out

    def _checkpoint(self) -> None:
        directory = self.config.checkpoint_dir
        directory.mkdir(parents=True, exist_ok=True)
        path = directory / f"step_{self.step:07d}.pt"
        torch.save(
            {
                "model": self.model.state_dict(),
                "optimiser": self.optimiser.state_dict(),
                "step": self.step,
                "elapsed_s": self.elapsed_s,
                "rng": self.rng.bit_generator.state,
                "torch_rng": torch.get_rng_state(),
                "history": self.history,
            },
            path,
        )
        (directory / "latest.txt").write_text(path.name, encoding="utf-8")

    def _resume(self) -> None:
        latest = self.config.checkpoint_dir / "latest.txt"
        if not latest.is_file():
            return
        saved = torch.load(
            self.config.checkpoint_dir / latest.read_text(encoding="utf-8").strip(),
            weights_only=False,
        )
        self.model.load_state_dict(saved["model"])
        self.optimiser.load_state_dict(saved["optimiser"])
        self.step, self.elapsed_s = int(saved["step"]), float(saved["elapsed_s"])
        self.rng.bit_generator.state = saved["rng"]
        torch.set_rng_state(saved["torch_rng"])
        self.history = list(saved["history"])


def _sampling_weights(
    mot: list[TrainingSequence], arena: list[TrainingSequence], arena_share: float
) -> np.ndarray:
    """Each sequence's chance to give a graph: by length within its kind, arena_share to the
    arena sequences together (when there are any)."""

    def by_length(sequences: list[TrainingSequence]) -> np.ndarray:
        lengths = np.array([len(s.frames) for s in sequences], dtype=float)
        return lengths / lengths.sum()

    if not arena:
        return by_length(mot)
    return np.concatenate([(1 - arena_share) * by_length(mot), arena_share * by_length(arena)])


def _check_arena(config: GlomotTrainConfig) -> None:
    """Training seeds only (< 10000) and a known scenario, else the reason."""
    from fleetsight.arena.seeds import require_training_seed

    from ...evaluation.arena import arena_config

    for seed in (*config.arena_seeds, config.arena_noise_seed):
        require_training_seed(seed)
    try:
        arena_config(config.arena_noise_seed, config.arena_scenario)
    except ValueError as error:
        raise ConfigError(f"--arena-scenario: {error}") from error
