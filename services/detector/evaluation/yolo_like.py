"""An architecture-only stand-in for an Ultralytics pose ONNX: random weights, Ultralytics layout.

No Ultralytics model file exists here and none can be downloaded, so the speed comparison and the
end-to-end backend test use our own KeypointNet at YOLOv8-nano widths and depths (the `large`
preset: width 1.0, repeats (1, 2, 2, 1), 1 class, 17 keypoints) wrapped to emit Ultralytics' one
output [B, 4 + C + 3K, N] (cx, cy, w, h in input pixels, sigmoid class scores, K × (x, y,
sigmoid visibility)). Its speed is that of a YOLOv8n-pose-sized network; its detections are
meaningless. Label it "yolo-n-pose-like architecture, random weights" wherever it is reported.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import torch
from torch import nn

from ..network.layout import anchor_points
from ..network.model import KeypointNet
from ..network.spec import PRESETS, NetworkSpec
from ..train.losses import decode_torch

LABEL = "yolo-n-pose-like architecture, random weights"


class UltralyticsLayoutNet(nn.Module):
    """KeypointNet whose output is rearranged into Ultralytics' pose layout (B, 4 + C + 3K, N)."""

    anchors: torch.Tensor  # buffers: (N, 2) px and (N,) px
    strides: torch.Tensor

    def __init__(self, spec: NetworkSpec, input_height: int, input_width: int) -> None:
        super().__init__()
        self.network = KeypointNet(spec)
        anchors, strides = anchor_points(input_height, input_width)
        self.register_buffer("anchors", torch.from_numpy(anchors))
        self.register_buffer("strides", torch.from_numpy(strides))

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        decoded = decode_torch(
            self.network(images), self.network.spec.layout, self.anchors, self.strides
        )
        centre = (decoded.boxes[..., :2] + decoded.boxes[..., 2:]) / 2.0
        size = decoded.boxes[..., 2:] - decoded.boxes[..., :2]
        keypoints = torch.cat(
            [decoded.keypoints, decoded.visibility_logits.sigmoid()[..., None]], dim=-1
        )
        rows = torch.cat(
            [centre, size, decoded.class_logits.sigmoid(), keypoints.flatten(2)], dim=-1
        )
        return rows.transpose(1, 2)


@dataclass(frozen=True)
class YoloLikeShape:
    """The stand-in's input (pixels) and network: by default YOLOv8n-pose's, our `large` preset
    with 1 class and 17 keypoints at 480x640."""

    input_height: int = 480
    input_width: int = 640
    width: float = PRESETS["large"]["width"]
    repeats: tuple[int, int, int, int] = PRESETS["large"]["repeats"]
    num_classes: int = 1
    num_keypoints: int = 17

    @property
    def spec(self) -> NetworkSpec:
        return NetworkSpec(
            num_classes=self.num_classes,
            num_keypoints=self.num_keypoints,
            embedding_dim=1,
            width=self.width,
            repeats=self.repeats,
        )


def export_yolo_like_onnx(
    path: str | Path,
    shape: YoloLikeShape | None = None,
    *,
    seed: int = 0,
    ultralytics_metadata: bool = True,
) -> Path:
    """Write the stand-in ONNX (fixed batch 1, as Ultralytics exports by default); returns it.
    ultralytics_metadata False: no metadata_props say its classes and keypoints."""
    import onnx

    shape = shape or YoloLikeShape()
    input_height, input_width = shape.input_height, shape.input_width
    num_classes, num_keypoints = shape.num_classes, shape.num_keypoints
    torch.manual_seed(seed)
    model = UltralyticsLayoutNet(shape.spec, input_height, input_width).eval()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(
            model,
            (torch.rand(1, 3, input_height, input_width),),
            str(path),
            dynamo=False,
            opset_version=17,
            input_names=["images"],
            output_names=["output0"],
        )
    graph = onnx.load(str(path))
    properties = {"description": LABEL}
    if ultralytics_metadata:  # the keys and Python-literal formatting of a real Ultralytics export
        properties.update(
            {
                "task": "pose",
                "names": str({i: f"robot{i}" for i in range(num_classes)}),
                "kpt_shape": str([num_keypoints, 3]),
                "imgsz": str([input_height, input_width]),
            }
        )
    for key, value in properties.items():
        entry = graph.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.save(graph, str(path))
    return path


def parameter_count(shape: YoloLikeShape | None = None) -> int:
    """Parameters of the stand-in's network (default: YOLOv8n-pose-sized)."""
    return sum(p.numel() for p in KeypointNet((shape or YoloLikeShape()).spec).parameters())
