"""A track's appearance gallery: its last L embeddings, and the cosine distance d2 to it."""

from __future__ import annotations

from collections import deque

import numpy as np


class AppearanceGallery:
    """R_i = {r_k}, k = 1..L: the most recent L unit embeddings of one track."""

    def __init__(self, size: int, embeddings: list[np.ndarray] | None = None) -> None:
        self._embeddings: deque[np.ndarray] = deque(embeddings or [], maxlen=size)

    def add(self, embedding: np.ndarray | None) -> None:
        if embedding is not None:
            self._embeddings.append(embedding)

    def __len__(self) -> int:
        return len(self._embeddings)

    @property
    def embeddings(self) -> list[np.ndarray]:
        return list(self._embeddings)

    def cosine_distances(self, embeddings: np.ndarray) -> np.ndarray:
        """d2 (M,): min over the gallery of 1 - r_j . r_k for unit embeddings (M, D).

        NaN where the gallery is empty or a dimension differs: no appearance to compare.
        """
        if not self._embeddings or embeddings.shape[0] == 0:
            return np.full(embeddings.shape[0], np.nan)
        gallery = np.stack(self._embeddings)
        if gallery.shape[1] != embeddings.shape[1]:
            return np.full(embeddings.shape[0], np.nan)
        distances: np.ndarray = np.min(1.0 - embeddings @ gallery.T, axis=1)
        return distances
