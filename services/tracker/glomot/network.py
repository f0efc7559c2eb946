"""SMPNet (the paper's Strong Message Passing Network): its forward pass and its weight file.

The forward pass is written once against a small array interface (ArrayOps), so the numpy
inference here and the torch training model (train/model.py) run the very same arithmetic; the
tracker service imports only this numpy side. The graph is held as edge lists (EdgeGraph): only
the edges pruning kept cost anything, and a batch of graphs is one disjoint graph.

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
from scipy import sparse

from fleetsight.common.errors import ConfigError

from .features import (
    CONTEXT_DIM,
    FEATURE_DIM,
    FEATURES,
    GROUPS,
    DetectionNodes,
    SourceNodes,
    edge_features,
)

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
    # False: the ablation's plain edge classifier (the SMP-off rows of the paper's Table 2): the
    # edge MLPs and the classifier on each edge's own features, no ACAM, no node stream, no
    # message passing, no TAM.
    message_passing: bool = True

    def parameter_shapes(self) -> dict[str, tuple[int, ...]]:
        """Every parameter's name and shape (weights (out, in), biases (out,), as torch's)."""
        h, f = self.hidden, FEATURE_DIM
        plain = {"edge1": (f, h), "edge2": (h, h), "classify1": (h, h), "classify2": (h, 1)}
        layers = (
            plain
            if not self.message_passing
            else {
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
        )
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
    def log1p(self, x: Any) -> Any: ...
    def row_max(self, x: Any) -> Any: ...
    def scatter_sum(self, values: Any, index: Any, size: int) -> Any: ...


class NumpyOps:
    """numpy's side; one instance per forward pass (it caches the scatter matrices of the
    graph's two index arrays)."""

    def __init__(self) -> None:
        self._scatter: dict[tuple[int, int], Any] = {}

    def cat(self, parts: list[np.ndarray]) -> np.ndarray:
        return np.concatenate(parts, axis=-1)

    def relu(self, x: np.ndarray) -> np.ndarray:
        return np.maximum(x, 0.0)

    def tanh(self, x: np.ndarray) -> np.ndarray:
        return np.tanh(x)

    def exp(self, x: np.ndarray) -> np.ndarray:
        return np.exp(x)

    def log1p(self, x: np.ndarray) -> np.ndarray:
        return np.log1p(x)

    def row_max(self, x: np.ndarray) -> np.ndarray:
        return np.max(x, axis=-1, keepdims=True)

    def scatter_sum(self, values: np.ndarray, index: np.ndarray, size: int) -> np.ndarray:
        """(size, H): the rows of values (E, H) summed by index (E,)."""
        key = (id(index), size)
        if key not in self._scatter:
            # A (size, E) 0/1 matrix: one product sums every node's edges (np.add.at costs ten
            # times more); dense while small (building a sparse one costs more there).
            count = len(index)
            if size * count <= 200_000:
                self._scatter[key] = (np.arange(size)[:, None] == index[None, :]).astype(np.float32)
            else:
                order = np.argsort(index, kind="stable")
                pointers = np.searchsorted(index[order], np.arange(size + 1))
                self._scatter[key] = sparse.csr_matrix(
                    (np.ones(count, dtype=np.float32), order, pointers), shape=(size, count)
                )
        summed: np.ndarray = self._scatter[key] @ values
        return summed


@dataclass(frozen=True)
class EdgeGraph:
    """The pruned bipartite graph as edge lists: E edges from source[e] (of sources) to
    detection[e] (of detections); x (E, F) features, context (E, 3), dt_s (E, 1) the source's
    seconds since last seen. Several graphs batch as one with offset indices."""

    x: Any
    context: Any
    dt_s: Any
    source: Any
    detection: Any
    sources: int
    detections: int


def acam_weights(params: dict[str, Any], context: Any, ops: ArrayOps, temperature: float) -> Any:
    """(..., 2) softmax weights (w_pos, w_app) of ACAM for contexts (..., 3)."""
    hidden = ops.relu(_linear(params, "acam1", context))
    logits = _linear(params, "acam2", hidden) / temperature
    logits = logits - ops.row_max(logits)
    weights = ops.exp(logits)
    return weights / (weights[..., 0:1] + weights[..., 1:2])


def forward(
    params: dict[str, Any], graph: EdgeGraph, ops: ArrayOps, arch: Architecture
) -> tuple[Any, Any]:
    """Edge logits (E,) and ACAM weights (E, 2) (0.5 each for the plain edge classifier)."""
    x = graph.x
    if not arch.message_passing:
        return _plain_forward(params, x, ops)
    weights = acam_weights(params, graph.context, ops, arch.temperature)
    app, pos = GROUPS["app"], GROUPS["pos"]
    scaled = ops.cat(
        [
            x[:, app[0] : app[1]] * (2 * weights[:, 1:2]),
            x[:, pos[0] : pos[1]] * (2 * weights[:, 0:1]),
            x[:, pos[1] :],
        ]
    )
    src, det = graph.source, graph.detection
    ones = 0 * x[:, :1] + 1
    source_count = ops.scatter_sum(ones, src, graph.sources)
    detection_count = ops.scatter_sum(ones, det, graph.detections)
    edge_stream = ops.relu(_linear(params, "edge2", ops.relu(_linear(params, "edge1", scaled))))
    edge = ops.relu(_linear(params, "encode_edge", scaled))
    source = ops.relu(
        _linear(params, "encode_source", _mean(edge, src, source_count, graph.sources, ops))
    )
    detection = ops.relu(
        _linear(
            params, "encode_detection", _mean(edge, det, detection_count, graph.detections, ops)
        )
    )
    time = ops.cat([graph.dt_s, ops.log1p(graph.dt_s)])
    initial = edge
    h = arch.hidden
    for _ in range(arch.steps):
        edge = ops.relu(
            _linear_parts(
                params,
                "update_edge",
                [(source, src), (detection, det), (edge, None), (initial, None)],
                h,
            )
        )
        to_source = ops.relu(
            _linear_parts(params, "message_source", [(detection, det), (edge, None)], h)
        )
        to_detection = ops.relu(
            _linear_parts(params, "message_detection", [(source, src), (edge, None)], h)
        )
        gathered_source = _time_aware(
            params, "tam_source", to_source, time, src, graph.sources, ops
        )
        gathered_detection = _time_aware(
            params, "tam_detection", to_detection, time, det, graph.detections, ops
        )
        source = ops.relu(_linear(params, "update_source", ops.cat([source, gathered_source])))
        detection = ops.relu(
            _linear(params, "update_detection", ops.cat([detection, gathered_detection]))
        )
    hidden = ops.relu(
        _linear_parts(
            params,
            "classify1",
            [(edge_stream, None), (edge, None), (source, src), (detection, det)],
            h,
        )
    )
    return _linear(params, "classify2", hidden)[:, 0], weights


def _plain_forward(params: dict[str, Any], x: Any, ops: ArrayOps) -> tuple[Any, Any]:
    """The plain edge classifier: MLPs on each edge's features alone."""
    edge = ops.relu(_linear(params, "edge2", ops.relu(_linear(params, "edge1", x))))
    hidden = ops.relu(_linear(params, "classify1", edge))
    return _linear(params, "classify2", hidden)[:, 0], 0 * x[:, :2] + 0.5


def _linear(params: dict[str, Any], name: str, x: Any) -> Any:
    return x @ params[f"{name}.weight"].T + params[f"{name}.bias"]


def _linear_parts(
    params: dict[str, Any], name: str, parts: list[tuple[Any, Any]], width: int
) -> Any:
    """The linear layer on the concatenation of parts, each (rows, width) and gathered to the
    edges by its index where one is given: node vectors are projected before they are gathered
    (S + D rows instead of E), the same sum as concatenating first."""
    weight = params[f"{name}.weight"]
    total = params[f"{name}.bias"]
    for k, (values, index) in enumerate(parts):
        projected = values @ weight[:, k * width : (k + 1) * width].T
        total = total + (projected if index is None else projected[index])
    return total


def _mean(values: Any, index: Any, count: Any, size: int, ops: ArrayOps) -> Any:
    """(size, H): each node's mean over its edges (zero for a node without edges)."""
    return ops.scatter_sum(values, index, size) / (count + (count == 0))


def _time_aware(
    params: dict[str, Any],
    name: str,
    messages: Any,
    time: Any,
    index: Any,
    size: int,
    ops: ArrayOps,
) -> Any:
    """TAM: each node's attention-weighted sum of its incoming messages (E, H) -> (size, H), a
    softmax over the node's edges of scores from each message and its edge's dt."""
    hidden = ops.tanh(_linear(params, f"{name}1", ops.cat([messages, time])))
    score = _linear(params, f"{name}2", hidden)
    # One shift for all nodes leaves each node's softmax as it is; the scores are bounded (a
    # linear map of tanh), so no node's exponentials underflow.
    weight = ops.exp(score - ops.row_max(score.T).T)
    total = ops.scatter_sum(weight, index, size)
    gathered = ops.scatter_sum(weight * messages, index, size)
    return gathered / (total + 1e-12)


@dataclass(frozen=True)
class SMPNet:
    """The numpy inference model: scores(x, context, mask, dt) -> edge probabilities (S, D)."""

    params: dict[str, np.ndarray]
    arch: Architecture
    metadata: dict[str, Any]

    def edge_scores(self, graph: EdgeGraph) -> np.ndarray:
        """(E,) probabilities in [0, 1] of the graph's edges."""
        if not len(graph.source):
            return np.zeros(0)
        logits, _ = forward(self.params, graph, NumpyOps(), self.arch)
        probability: np.ndarray = 1.0 / (1.0 + np.exp(-np.clip(logits, -30, 30)))
        return probability

    @property
    def size_bytes(self) -> int:
        return sum(int(p.nbytes) for p in self.params.values())


def edge_graph(
    sources: SourceNodes, detections: DetectionNodes, mask: np.ndarray, motion_update: bool = True
) -> EdgeGraph:
    """The edges kept by mask (S, D) with their features, as an EdgeGraph (float32)."""
    source, detection = np.nonzero(mask)
    x, context = edge_features(sources, detections, source, detection, motion_update)
    return EdgeGraph(
        x=x,
        context=context,
        dt_s=sources.dt_s[source].astype(np.float32)[:, None],
        source=source,
        detection=detection,
        sources=len(sources),
        detections=len(detections),
    )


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
