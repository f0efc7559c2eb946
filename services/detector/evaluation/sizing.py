"""Forward-pass time of candidate network widths and input sizes (torch eager, CPU).

    python -m fleetsight.detector.evaluation.sizing --threads 2 --json /tmp/detector_sizing.json
    python -m fleetsight.detector.evaluation.sizing --threads 2 --frames   # + Detector per frame

Prints the median over `--repeats` timed forward passes of one image per (width, input) pair; with
`--frames`, also the whole `Detector.detect` (letterbox, forward, decode, Soft-NMS, inverse mapping)
of the shipped weights on rendered 640x480 and 1920x1080 arena frames (training seed 1). This is the
sizing measurement behind the default; the per-frame benchmark with ONNX Runtime is
`fleetsight bench detector`.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch

from ..network.model import KeypointNet
from ..network.spec import PRESETS, NetworkSpec

CANDIDATE_INPUTS = ((256, 320), (288, 384), (320, 416), (480, 640))
CANDIDATE_WIDTHS = (
    (0.25, (1, 1, 1, 1)),
    (0.5, (1, 1, 1, 1)),
    (0.75, (1, 1, 1, 1)),
    (PRESETS["large"]["width"], PRESETS["large"]["repeats"]),
)


def time_forward(spec: NetworkSpec, height: int, width: int, repeats: int) -> float:
    """Median milliseconds of one forward pass of a (1, 3, height, width) input."""
    network = KeypointNet(spec).eval()
    images = torch.rand(1, 3, height, width)
    timings = []
    with torch.inference_mode():
        for index in range(repeats + 3):
            start = time.perf_counter()
            network(images)
            if index >= 3:  # the first passes allocate and pick kernels
                timings.append(1000.0 * (time.perf_counter() - start))
    return sorted(timings)[len(timings) // 2]


def time_detector(repeats: int) -> list[dict[str, object]]:
    """Median and p90 ms of Detector.detect (shipped weights), one rendered frame per preset."""
    from fleetsight.arena.scene import Arena

    from ..backends.detector import Detector
    from ..backends.torch_backend import TorchBackend

    detector = Detector(TorchBackend())
    rows = []
    for preset in ("d435i_640x480", "d435i_1920x1080"):
        image = Arena.from_config({"seed": 1, "camera": {"preset": preset}}).render(0)[0]
        timings = []
        for index in range(repeats + 3):
            start = time.perf_counter()
            detector.detect([image])
            if index >= 3:
                timings.append(1000.0 * (time.perf_counter() - start))
        timings.sort()
        rows.append(
            {
                "frame": f"{image.shape[1]}x{image.shape[0]}",
                "backend": "torch",
                "input": f"{detector.backend.input_size[0]}x{detector.backend.input_size[1]}",
                "median_ms": round(timings[len(timings) // 2], 1),
                "p90_ms": round(timings[int(0.9 * (len(timings) - 1))], 1),
            }
        )
        print(f"Detector.detect {rows[-1]}")
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--json", type=Path)
    parser.add_argument(
        "--frames", action="store_true", help="also time the shipped Detector per camera frame"
    )
    arguments = parser.parse_args(argv)
    torch.set_num_threads(arguments.threads)
    rows = []
    for width, repeats in CANDIDATE_WIDTHS:
        spec = NetworkSpec(num_classes=3, num_keypoints=22, width=width, repeats=repeats)
        parameters = sum(p.numel() for p in KeypointNet(spec).parameters())
        for height, input_width in CANDIDATE_INPUTS:
            milliseconds = time_forward(spec, height, input_width, arguments.repeats)
            rows.append(
                {
                    "width": width,
                    "repeats": list(repeats),
                    "parameters": parameters,
                    "input": f"{height}x{input_width}",
                    "threads": arguments.threads,
                    "median_ms": round(milliseconds, 1),
                }
            )
            print(
                f"width {width:<5} repeats {repeats} {parameters / 1e6:.2f} M params  "
                f"input {height}x{input_width}: {milliseconds:6.1f} ms"
            )
    frames = time_detector(arguments.repeats) if arguments.frames else []
    for row in frames:
        row["threads"] = arguments.threads
    if arguments.json:
        arguments.json.write_text(
            json.dumps({"runs": rows, "frames": frames}, indent=1) + "\n", encoding="utf-8"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
