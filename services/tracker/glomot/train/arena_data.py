"""Arena training sequences: the simulator's truth on training seeds, with perception's noise.

GLoMOT runs on the arena's floor poses (state_space world: a pose (x, y) is a box (x, y, L, L)),
so its arena training graphs are made of poses. Rendering and perceiving every training frame
costs the CPU minutes per hundred frames; instead the real perception chain (the keypoint
network and PnP-FT, as `eval tracking --arena` runs them) perceives the first frames of one
training seed once, and what it got wrong is measured against the truth there (NoiseModel):

* misses: the fraction of in-view robots without a pose within MATCH_M, by how many of the
  robot's keypoints in the image are visible (occlusion drives misses);
* position errors: the matched poses' (dx, dy) from the truth, kept as samples;
* the poses' own std (from their covariance), kept as samples (it widens the pruning gate);
* false positives: poses matched to no robot, per frame, with their offsets from the nearest
  robot (PnP on a misread or doubled detection lands near a robot, not anywhere).

Training sequences then take each frame's truth (arena.truth: no pixels rendered) and draw
misses, errors, std and false positives from those measured samples. Only seeds below 10,000
are accepted (fleetsight.arena.seeds.require_training_seed): the evaluation seeds never are.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from scipy.optimize import linear_sum_assignment

from ..settings import GlomotSettings
from .data import Frame, TrainingSequence

if TYPE_CHECKING:
    from fleetsight.arena.truth import FrameTruth

MATCH_M = 0.15  # a pose this close to a robot is that robot's (half the smallest robot's length)
VISIBILITY_BINS = (0.0, 0.34, 0.67, 1.01)  # visible fraction of a robot's keypoints in the image


@dataclass
class NoiseModel:
    """What perception got wrong on measured frames of a training seed (see the module)."""

    seed: int
    frames: int  # perceived (the sequence's first)
    scenario: str
    miss_rate: list[float]  # per VISIBILITY_BINS interval
    robots: list[int]  # robots seen per interval (how much each rate rests on)
    errors_m: list[list[float]] = field(default_factory=list)  # (dx, dy) samples
    std_m: list[float] = field(default_factory=list)  # the poses' own position std
    false_positives_per_frame: float = 0.0
    false_positive_offsets_m: list[list[float]] = field(default_factory=list)

    def save(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(asdict(self)) + "\n", encoding="utf-8")

    @classmethod
    def load(cls, path: Path) -> NoiseModel:
        return cls(**json.loads(path.read_text(encoding="utf-8")))


def robot_positions(truth: FrameTruth) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """In-view robots' floor positions (N, 2) m, IDs (N,) and visible keypoint fractions (N,)."""
    robots = truth.in_view()
    position = np.array([r.T_world_robot[:2, 3] for r in robots], dtype=float).reshape(-1, 2)
    ids = np.array([r.robot_id for r in robots], dtype=int)
    visible = np.array(
        [
            int(np.count_nonzero(r.visibility == 2)) / max(int(np.count_nonzero(r.visibility)), 1)
            for r in robots
        ]
    )
    return position, ids, visible


def measure_noise(
    seed: int, frames: int, scenario: str = "default", model_path: str | None = None
) -> NoiseModel:
    """Render and perceive the first `frames` frames of training seed `seed` (the harness's
    `perceive`, the real chain) and measure the NoiseModel against the simulator's truth."""
    from fleetsight.arena.scene import Arena
    from fleetsight.arena.seeds import require_training_seed

    from ...deepsort.observation import Observation, build_observations
    from ...evaluation.arena import arena_config, perceive

    config = arena_config(require_training_seed(seed), scenario)
    perceived = perceive(seed, frames, model_path, scenario)
    arena = Arena.from_config(config)
    bins = len(VISIBILITY_BINS) - 1
    seen, missed = np.zeros(bins), np.zeros(bins)
    errors, stds, offsets, false_positives = [], [], [], 0
    for index, frame in enumerate(perceived.frames):
        observations, _ = build_observations(frame.poses, Observation.from_pose)
        position, _, visible = robot_positions(arena.truth(index))
        measured = np.array([o.measurement[:2] for o in observations]).reshape(-1, 2)
        matched_robot, matched_pose = _match(position, measured)
        which = np.clip(np.digitize(visible, VISIBILITY_BINS) - 1, 0, bins - 1)
        np.add.at(seen, which, 1)
        hit = np.zeros(len(position), dtype=bool)
        hit[matched_robot] = True
        np.add.at(missed, which[~hit], 1)
        for r, p in zip(matched_robot, matched_pose, strict=True):
            errors.append((measured[p] - position[r]).tolist())
            std = observations[p].measurement_std
            stds.append(0.0 if std is None else float(np.max(std[:2])))
        for p in sorted(set(range(len(measured))) - set(matched_pose.tolist())):
            false_positives += 1
            if len(position):
                nearest = np.argmin(np.linalg.norm(position - measured[p], axis=1))
                offsets.append((measured[p] - position[nearest]).tolist())
    return NoiseModel(
        seed=seed,
        frames=frames,
        scenario=scenario,
        miss_rate=(missed / np.maximum(seen, 1)).round(4).tolist(),
        robots=seen.astype(int).tolist(),
        errors_m=errors,
        std_m=stds,
        false_positives_per_frame=false_positives / max(frames, 1),
        false_positive_offsets_m=offsets,
    )


def _match(truth: np.ndarray, measured: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Robot and pose indices paired (Hungarian on floor distance, pairs within MATCH_M)."""
    if not len(truth) or not len(measured):
        return np.zeros(0, dtype=int), np.zeros(0, dtype=int)
    distance = np.linalg.norm(truth[:, None, :] - measured[None, :, :], axis=2)
    rows, columns = linear_sum_assignment(distance)
    keep = distance[rows, columns] <= MATCH_M
    return rows[keep], columns[keep]


def arena_training_sequence(
    seed: int,
    frames: int,
    noise: NoiseModel,
    settings: GlomotSettings,
    scenario: str = "default",
) -> TrainingSequence:
    """Training seed `seed`'s truth for `frames` frames with noise drawn from `noise`, as poses
    on the floor (boxes (x, y, L, L), L = settings.world.object_size_m; pseudo-depth 0)."""
    from fleetsight.arena.scene import Arena
    from fleetsight.arena.seeds import require_training_seed

    from ...evaluation.arena import arena_config

    arena = Arena.from_config(arena_config(require_training_seed(seed), scenario))
    rng = np.random.default_rng([seed, 0x6E01])
    size = settings.world.object_size_m
    errors = np.array(noise.errors_m, dtype=float).reshape(-1, 2)
    stds = np.array(noise.std_m or [0.0], dtype=float)
    offsets = np.array(noise.false_positive_offsets_m, dtype=float).reshape(-1, 2)
    bins = len(VISIBILITY_BINS) - 1
    out = []
    for index in range(frames):
        position, ids, visible = robot_positions(arena.truth(index))
        which = np.clip(np.digitize(visible, VISIBILITY_BINS) - 1, 0, bins - 1)
        kept = rng.random(len(position)) >= np.array(noise.miss_rate)[which]
        position, ids = position[kept], ids[kept]
        if len(errors):
            position = position + errors[rng.integers(len(errors), size=len(position))]
        ghosts = rng.poisson(noise.false_positives_per_frame) if len(offsets) else 0
        if ghosts and len(position):
            near = position[rng.integers(len(position), size=ghosts)]
            position = np.vstack(
                [position, near + offsets[rng.integers(len(offsets), size=ghosts)]]
            )
            ids = np.concatenate([ids, np.full(ghosts, -1)])
        count = len(position)
        box = np.column_stack([position, np.full((count, 2), size)])
        std = stds[rng.integers(len(stds), size=count)] / size
        out.append(Frame(box, ids, np.zeros(count), std))
    return TrainingSequence(f"arena-{scenario}-{seed}", arena.fps, out, world=True)
