"""A lab's path, end to end through the CLI: a labelled set in a domain training never saw (the
held-out striped floor, over-exposed light), scored, fine-tuned on, scored again."""

import json

import pytest

from fleetsight.arena.floor import FLOOR_STYLES, HELD_OUT_FLOOR_STYLES
from fleetsight.cli import main

pytestmark = pytest.mark.timeout(300)


def _keypoint_ap(labels, images, tmp_path, name, *model_flags) -> float:
    report = tmp_path / f"{name}.json"
    assert (
        main(
            [
                "eval",
                "detector",
                "--coco",
                str(labels),
                "--images",
                str(images),
                *model_flags,
                "--json",
                str(report),
            ]
        )
        == 0
    )
    return json.loads(report.read_text())["by_height"]["all"]["keypoint_ap"]


def test_fine_tuning_on_a_new_domain_raises_its_keypoint_ap(tmp_path):
    assert (
        "stripes" in HELD_OUT_FLOOR_STYLES and "stripes" not in FLOOR_STYLES
    )  # training never draws it
    labelled = tmp_path / "lab"
    assert (
        main(
            [
                "sim",
                "export",
                "--frames",
                "6",
                "--seed",
                "10020",
                "--floor",
                "stripes",
                "--light-gain",
                "1.6,1.8",
                "--out",
                str(labelled),
            ]
        )
        == 0
    )
    labels = labelled / "annotations_coco.json"
    before = _keypoint_ap(labels, labelled, tmp_path, "before")
    detector, refiner = tmp_path / "detector.pt", tmp_path / "refiner.pt"
    assert (
        main(
            [
                "train",
                "detector",
                "--coco",
                str(labels),
                "--images",
                str(labelled),
                "--steps",
                "30",
                "--batch",
                "4",
                "--out",
                str(detector),
                "--refiner-out",
                str(refiner),
            ]
        )
        == 0
    )
    after = _keypoint_ap(
        labels, labelled, tmp_path, "after", "--model", str(detector), "--refiner", str(refiner)
    )
    assert after > before + 0.05, f"keypoint AP {before:.3f} -> {after:.3f}"
