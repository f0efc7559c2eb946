"""The torch twin of network.py: the same forward pass (network.forward) on torch tensors, the
training losses, and the export to the numpy weight file the tracker loads."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from ..network import Architecture, EdgeGraph, forward, save_weights

FOCAL_GAMMA = 2.0
FOCAL_ALPHA = 0.25
LAMBDA_APP, LAMBDA_DEPTH, LAMBDA_FEET = 0.05, 0.02, 0.01


class TorchOps:
    def cat(self, parts: list[torch.Tensor]) -> torch.Tensor:
        return torch.cat(parts, dim=-1)

    def relu(self, x: torch.Tensor) -> torch.Tensor:
        return torch.relu(x)

    def tanh(self, x: torch.Tensor) -> torch.Tensor:
        return torch.tanh(x)

    def exp(self, x: torch.Tensor) -> torch.Tensor:
        return torch.exp(x)

    def log1p(self, x: torch.Tensor) -> torch.Tensor:
        return torch.log1p(x)

    def row_max(self, x: torch.Tensor) -> torch.Tensor:
        return torch.amax(x, dim=-1, keepdim=True).detach()

    def scatter_sum(self, values: torch.Tensor, index: torch.Tensor, size: int) -> torch.Tensor:
        out = torch.zeros((size, values.shape[1]), dtype=values.dtype)
        return out.index_add(0, index, values)


class TorchSMPNet(nn.Module):
    def __init__(self, arch: Architecture | None = None) -> None:
        super().__init__()
        self.arch = arch or Architecture()
        layers = {}
        for name, shape in self.arch.parameter_shapes().items():
            if name.endswith(".weight"):
                layers[name[: -len(".weight")]] = nn.Linear(shape[1], shape[0])
        self.layers = nn.ModuleDict(layers)

    def parameters_by_name(self) -> dict[str, torch.Tensor]:
        return {
            f"{name}.{kind}": getattr(layer, kind)
            for name, layer in self.layers.items()
            for kind in ("weight", "bias")
        }

    def forward(self, graph: EdgeGraph) -> tuple[torch.Tensor, torch.Tensor]:
        """Edge logits (E,) and ACAM weights (E, 2)."""
        logits, weights = forward(self.parameters_by_name(), graph, TorchOps(), self.arch)
        return logits, weights

    def numpy_parameters(self) -> dict[str, np.ndarray]:
        return {k: v.detach().cpu().numpy().copy() for k, v in self.parameters_by_name().items()}

    def export(self, path: Path, metadata: dict[str, Any]) -> None:
        save_weights(path, self.numpy_parameters(), self.arch, metadata)


def losses(
    logits: torch.Tensor,
    weights: torch.Tensor,
    graph: EdgeGraph,
    label: torch.Tensor,
    gap: torch.Tensor,
) -> dict[str, torch.Tensor]:
    """Focal loss over the kept edges (E,) plus the temporal-consistency terms on the true ones.

    The terms of eqs. 5-7 read the features as SMPNet sees them after ACAM: the appearance
    distance scaled by 2 w_app and the foot displacement (in source heights, per frame of gap
    n) scaled by 2 w_pos, so they regularise ACAM on true pairs; the pseudo-depth difference is
    an input ACAM does not scale, so L_depth is reported but carries no gradient.
    """
    x = graph.x
    probability = torch.sigmoid(logits)
    bce = nn.functional.binary_cross_entropy_with_logits(logits, label, reduction="none")
    p_true = probability * label + (1 - probability) * (1 - label)
    alpha = FOCAL_ALPHA * label + (1 - FOCAL_ALPHA) * (1 - label)
    cls = (alpha * (1 - p_true) ** FOCAL_GAMMA * bce).mean()
    count = label.sum().clamp(min=1)
    app = (2 * weights[:, 1] * x[:, 0] * label).sum() / count
    depth = (x[:, 12] * label).sum() / count
    foot = torch.linalg.vector_norm(x[:, 2:4], dim=-1) / gap
    feet = (2 * weights[:, 0] * foot * label).sum() / count
    total = cls + LAMBDA_APP * app + LAMBDA_DEPTH * depth + LAMBDA_FEET * feet
    return {"total": total, "cls": cls, "app": app, "depth": depth, "feet": feet}
