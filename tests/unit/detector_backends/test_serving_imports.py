"""The detector service behind the ONNX backend loads what it serves and nothing else: no torch, no
training, fine-tuning or evaluation code, no simulator (docs/detector.md, "What the service loads").
Checked in a fresh interpreter, since this test session has imported all of them already."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

SERVE = """
import json, sys
import numpy as np
from fleetsight.detector.service import DetectorService
from fleetsight.detector.settings import DetectorSettings

settings = DetectorSettings(model={"backend": "onnx", "weights": sys.argv[1]})
service = DetectorService(None, settings)  # the runtime is only used by run()
frame = np.zeros((48, 64, 3), np.uint8)
service.detector.detect(frame)
from fleetsight.detector.backends.loading import detector_from_settings

detector = detector_from_settings(settings.model)
refined = detector.refiner.refine([frame], [np.array([[8.0, 8.0, 40.0, 30.0]])])
print(json.dumps({
    "name": service.detector.name,
    "refiner": type(detector.refiner._runtime).__name__,
    "refined": list(refined[0].keypoints.shape),
    "modules": sorted(sys.modules),
}))
"""

NOT_SERVED = (
    "torch",
    "tqdm",
    "matplotlib",
    "pycocotools",
    "fleetsight.arena",
    "fleetsight.detector.train",
    "fleetsight.detector.finetune",
    "fleetsight.detector.evaluation",
    "fleetsight.detector.export_onnx",
    "fleetsight.detector.model_file",
)


def test_the_onnx_detector_service_imports_no_torch_training_or_simulator(tiny_onnx: Path):
    result = subprocess.run(
        [sys.executable, "-c", SERVE, str(tiny_onnx)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    report = json.loads(result.stdout.strip().splitlines()[-1])
    # It served: our ONNX export, the refiner's ONNX export beside it, a refined robot.
    assert report["name"] == f"network:{tiny_onnx.name}"
    assert report["refiner"] == "OnnxRefinerRuntime"
    assert report["refined"] == [1, 22, 3]
    loaded = [
        module
        for module in report["modules"]
        if any(module == name or module.startswith(name + ".") for name in NOT_SERVED)
    ]
    assert loaded == []
