"""SMPNet (the paper's Strong Message Passing Network): its forward pass and its weight file.

The forward pass is written once against a small array interface (ArrayOps), so the numpy
inference here and the torch training model (train/model.py) run the very same arithmetic; the
tracker service imports only this numpy side. Shapes: edge features x (..., S, D, F), ACAM
context (..., S, D, 3), edge mask (..., S, D) (1 kept, 0 pruned), dt (..., S) seconds.

1. ACAM: context -> MLP -> softmax(z / T), T = 0.5 -> (w_pos, w_app); the position group is
   scaled by 2 w_pos, the appearance group by 2 w_app (2: equal weights leave them as they are).
2. Edge-centric stream: two edge MLPs on the re-weighted features.
3. Node-centric stream: an edge encoder, a node encoder (masked mean of a node's edges), then
   `steps` rounds of message passing: edge update from both nodes, node MLP messages, the
   time-aware attention (TAM: each node's softmax over its incoming messages, each scored with
   its edge's dt), node update.
4. Classifier MLP on both streams' edge vectors and both end nodes -> one logit per edge.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from fleetsight.common.errors import ConfigError

from .features import CONTEXT_DIM, FEATURE_DIM, FEATURES, GROUPS

FORMAT = "fleetsight.glomot-weights.v1"
SHIPPED_WEIGHTS = Path(__file__).with_name("weights") / "glomot_mot17.npz"


class GlomotWeightsError(ConfigError):
    """A weight file that is missing, unreadable or made for another feature layout."""


@dataclass(frozen=True)
class Architecture:
    hidden: int = 32
    steps: int = 3
    acam_hidden: int = 16
    tam_hidden: int = 16
    temperature: float = 0.5

    def parameter_shapes(self) -> dict[str, tuple[int, ...]]:
        """Every parameter's name and shape (weights (out, in), biases (out,), as torch's)."""
        h, f = self.hidden, FEATURE_DIM
        layers = {
            "acam1": (CONTEXT_DIM, self.acam_hidden),
            "acam2": (self.acam_hidden, 2),
            "edge1": (f, h),
            "edge2": (h, h),
            "encode_edge": (f, h),
            "encode_source": (h, h),
            "encode_detection": (h, h),
            "update_edge": (4 * h, h),
            "message_source": (2 * h, h),
            "message_detection": (2 * h, h),
            "tam_source1": (h + 2, self.tam_hidden),
            "tam_source2": (self.tam_hidden, 1),
            "tam_detection1": (h + 2, self.tam_hidden),
            "tam_detection2": (self.tam_hidden, 1),
            "update_source": (2 * h, h),
            "update_detection": (2 * h, h),
            "classify1": (4 * h, h),
            "classify2": (h, 1),
        }
        shapes: dict[str, tuple[int, ...]] = {}
        for name, (fan_in, fan_out) in layers.items():
            shapes[f"{name}.weight"] = (fan_out, fan_in)
            shapes[f"{name}.bias"] = (fan_out,)
        return shapes


class ArrayOps(Protocol):
    """The handful of array operations the forward pass needs (numpy here, torch in train/)."""

    def cat(self, parts: list[Any]) -> Any: ...
    def relu(self, x: Any) -> Any: ...
    def tanh(self, x: Any) -> Any: ...
    def exp(self, x: Any) -> Any: ...
    def amax(self, x: Any, axis: int) -> Any: ...
    def sum(self, x: Any, axis: int) -> Any: ...
    def log1p(self, x: Any) -> Any: ...


class NumpyOps:
    def cat(self, parts: list[np.ndarray]) -> np.ndarray:
        return np.concatenate(parts, axis=-1)

    def relu(self, x: np.ndarray) -> np.ndarray:
        return np.maximum(x, 0.0)

    def tanh(self, x: np.ndarray) -> np.ndarray:
        return np.tanh(x)

    def exp(self, x: np.ndarray) -> np.ndarray:
        return np.exp(x)

    def amax(self, x: np.ndarray, axis: int) -> np.ndarray:
        return np.max(x, axis=axis, keepdims=True)

    def sum(self, x: np.ndarray, axis: int) -> np.ndarray:
        return np.sum(x, axis=axis, keepdims=True)

    def log1p(self, x: np.ndarray) -> np.ndarray:
        return np.log1p(x)


def acam_weights(params: dict[str, Any], context: Any, ops: ArrayOps, temperature: float) -> Any:
    """(..., 2) softmax weights (w_pos, w_app) of ACAM for contexts (..., 3)."""
    hidden = ops.relu(_linear(params, "acam1", context))
    logits = _linear(params, "acam2", hidden) / temperature
    logits = logits - ops.amax(logits, -1)
    weights = ops.exp(logits)
    return weights / ops.sum(weights, -1)


def forward(
    params: dict[str, Any],
    x: Any,
    context: Any,
    mask: Any,
    dt_s: Any,
    ops: ArrayOps,
    arch: Architecture,
) -> tuple[Any, Any]:
    """Edge logits (..., S, D) and ACAM weights (..., S, D, 2)."""
    weights = acam_weights(params, context, ops, arch.temperature)
    app, pos = GROUPS["app"], GROUPS["pos"]
    scaled = ops.cat(
        [
            x[..., app[0] : app[1]] * (2 * weights[..., 1:2]),
            x[..., pos[0] : pos[1]] * (2 * weights[..., 0:1]),
            x[..., pos[1] :],
        ]
    )
    edge_mask = mask[..., None]
    edge_stream = ops.relu(_linear(params, "edge2", ops.relu(_linear(params, "edge1", scaled))))
    edge = ops.relu(_linear(params, "encode_edge", scaled)) * edge_mask
    source = ops.relu(_linear(params, "encode_source", _masked_mean(edge, edge_mask, -2, ops)))
    detection = ops.relu(
        _linear(params, "encode_detection", _masked_mean(edge, edge_mask, -3, ops))
    )
    time = dt_s[..., :, None, None] + 0 * x[..., :1]  # (..., S, D, 1): each edge's source dt
    time = ops.cat([time, ops.log1p(time)])
    initial = edge
    for _ in range(arch.steps):
        source_at, detection_at = _broadcast(source, detection, edge)
        edge = ops.relu(
            _linear(params, "update_edge", ops.cat([source_at, detection_at, edge, initial]))
        )
        edge = edge * edge_mask
        to_source = ops.relu(_linear(params, "message_source", ops.cat([detection_at, edge])))
        to_detection = ops.relu(_linear(params, "message_detection", ops.cat([source_at, edge])))
        gathered_source = _time_aware(params, "tam_source", to_source, time, edge_mask, -2, ops)
        gathered_detection = _time_aware(
            params, "tam_detection", to_detection, time, edge_mask, -3, ops
        )
        source = ops.relu(_linear(params, "update_source", ops.cat([source, gathered_source])))
        detection = ops.relu(
            _linear(params, "update_detection", ops.cat([detection, gathered_detection]))
        )
    source_at, detection_at = _broadcast(source, detection, edge)
    hidden = ops.relu(
        _linear(params, "classify1", ops.cat([edge_stream, edge, source_at, detection_at]))
    )
    return _linear(params, "classify2", hidden)[..., 0], weights


def _linear(params: dict[str, Any], name: str, x: Any) -> Any:
    return x @ params[f"{name}.weight"].T + params[f"{name}.bias"]


def _masked_mean(values: Any, mask: Any, axis: int, ops: ArrayOps) -> Any:
    """Mean over kept edges along axis (-2: a source's edges, -3: a detection's), axis dropped."""
    total = ops.sum(values * mask, axis)
    count = ops.sum(mask, axis)
    mean = total / (count + (count == 0))
    return mean[..., 0, :, :] if axis == -3 else mean[..., :, 0, :]


def _broadcast(source: Any, detection: Any, edge: Any) -> tuple[Any, Any]:
    """Source (..., S, H) and detection (..., D, H) vectors at every edge (..., S, D, H)."""
    zero = 0 * edge
    return source[..., :, None, :] + zero, detection[..., None, :, :] + zero


def _time_aware(
    params: dict[str, Any],
    name: str,
    messages: Any,
    time: Any,
    mask: Any,
    axis: int,
    ops: ArrayOps,
) -> Any:
    """TAM: a node's attention-weighted sum of its incoming messages (..., S|D, H), each message
    scored from itself and its edge's dt; pruned edges get no weight."""
    score = _linear(
        params, f"{name}2", ops.tanh(_linear(params, f"{name}1", ops.cat([messages, time])))
    )
    score = score * mask - 1e4 * (1 - mask)
    score = score - ops.amax(score, axis)
    weight = ops.exp(score) * mask
    weight = weight / (ops.sum(weight, axis) + 1e-9)
    gathered = ops.sum(weight * messages, axis)
    return gathered[..., 0, :, :] if axis == -3 else gathered[..., :, 0, :]


@dataclass(frozen=True)
class SMPNet:
    """The numpy inference model: scores(x, context, mask, dt) -> edge probabilities (S, D)."""

    params: dict[str, np.ndarray]
    arch: Architecture
    metadata: dict[str, Any]

    def logits(
        self, x: np.ndarray, context: np.ndarray, mask: np.ndarray, dt_s: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Edge logits (S, D) and ACAM weights (S, D, 2)."""
        logits, weights = forward(
            self.params,
            x.astype(np.float32),
            context.astype(np.float32),
            mask.astype(np.float32),
            dt_s.astype(np.float32),
            NumpyOps(),
            self.arch,
        )
        return logits, weights

    def scores(
        self, x: np.ndarray, context: np.ndarray, mask: np.ndarray, dt_s: np.ndarray
    ) -> np.ndarray:
        """(S, D) probabilities in [0, 1]; 0 on pruned edges."""
        if not mask.any():
            return np.zeros(mask.shape)
        logits, _ = self.logits(x, context, mask, dt_s)
        probability: np.ndarray = 1.0 / (1.0 + np.exp(-np.clip(logits, -30, 30)))
        return np.where(mask, probability, 0.0)

    @property
    def size_bytes(self) -> int:
        return sum(int(p.nbytes) for p in self.params.values())


def random_model(seed: int = 0, arch: Architecture | None = None) -> SMPNet:
    """An untrained SMPNet (the torch initialisation's uniform fan-in bounds)."""
    arch = arch or Architecture()
    rng = np.random.default_rng(seed)
    params = {}
    for name, shape in arch.parameter_shapes().items():
        fan_in = (
            shape[-1]
            if name.endswith("weight")
            else arch.parameter_shapes()[name.replace("bias", "weight")][1]
        )
        bound = 1.0 / np.sqrt(fan_in)
        params[name] = rng.uniform(-bound, bound, shape).astype(np.float32)
    return SMPNet(params, arch, {"format": FORMAT, "features": list(FEATURES), "trained": False})


def save_weights(
    path: Path, params: dict[str, np.ndarray], arch: Architecture, metadata: dict[str, Any]
) -> None:
    """Write weights and their metadata (format, feature layout, architecture, training record)."""
    document = {
        **metadata,
        "format": FORMAT,
        "features": list(FEATURES),
        "architecture": arch.__dict__,
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {name: np.asarray(value, dtype=np.float32) for name, value in params.items()}
    with path.open("wb") as stream:
        np.savez(stream, __metadata__=np.array(json.dumps(document)), **arrays)  # type: ignore[arg-type]


def load_weights(path: str | Path | None = None) -> SMPNet:
    """The SMPNet at path (the shipped file for None); GlomotWeightsError says what is wrong."""
    path = Path(path) if path is not None else SHIPPED_WEIGHTS
    try:
        with np.load(path, allow_pickle=False) as archive:
            arrays = {name: archive[name] for name in archive.files}
    except (OSError, ValueError) as error:
        raise GlomotWeightsError(f"cannot read GLoMOT weights {path}: {error}") from error
    if "__metadata__" not in arrays:
        raise GlomotWeightsError(f"GLoMOT weights {path} carry no metadata")
    try:
        metadata = json.loads(str(arrays.pop("__metadata__")))
        arch = Architecture(**metadata["architecture"])
    except (ValueError, KeyError, TypeError) as error:
        raise GlomotWeightsError(f"GLoMOT weights {path}: bad metadata ({error})") from error
    if metadata.get("format") != FORMAT:
        raise GlomotWeightsError(
            f"GLoMOT weights {path} have format {metadata.get('format')!r}, expected {FORMAT!r}"
        )
    if list(metadata.get("features", [])) != list(FEATURES):
        raise GlomotWeightsError(
            f"GLoMOT weights {path} were trained on the features {metadata.get('features')}, this "
            f"tracker computes {list(FEATURES)}: retrain with `fleetsight train glomot`"
        )
    expected = arch.parameter_shapes()
    for name, shape in expected.items():
        if name not in arrays:
            raise GlomotWeightsError(f"GLoMOT weights {path} lack parameter {name}")
        if arrays[name].shape != shape:
            raise GlomotWeightsError(
                f"GLoMOT weights {path}: {name} has shape {arrays[name].shape}, expected {shape}"
            )
        if not np.all(np.isfinite(arrays[name])):
            raise GlomotWeightsError(f"GLoMOT weights {path}: {name} holds non-finite numbers")
    extra = sorted(set(arrays) - set(expected))
    if extra:
        raise GlomotWeightsError(f"GLoMOT weights {path} hold unknown parameters {extra}")
    params = {name: arrays[name].astype(np.float32) for name in expected}
    return SMPNet(params, arch, metadata)
