"""A lab's own COCO-keypoint labels: reading them, scoring them, fine-tuning on them."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from fleetsight.cli import main
from fleetsight.common.errors import ConfigError
from fleetsight.detector.backends.detector import DetectorParams
from fleetsight.detector.backends.loading import detector_for, load_backend
from fleetsight.detector.finetune.coco_labels import load_coco_keypoints
from fleetsight.detector.finetune.loop import FinetuneConfig, FineTuner
from fleetsight.detector.model_file import load_model_file
from fleetsight.detector.softnms import SoftNmsParams
from fleetsight.robots.registry import load_registry

REGISTRY = load_registry()


@pytest.fixture(scope="module")
def labelled_set(tmp_path_factory):
    """Two arena frames exported with COCO keypoint labels, an evaluation seed."""
    folder = tmp_path_factory.mktemp("labelled") / "set"
    assert main(["sim", "export", "--frames", "2", "--seed", "10011", "--out", str(folder)]) == 0
    return folder / "annotations_coco.json", folder


def test_labels_are_read_in_registry_keypoint_order(labelled_set):
    labels, images = labelled_set
    document = json.loads(labels.read_text())
    # Shuffle one category's keypoint list (and its annotations' triples) the way another tool might
    # order them.
    category = document["categories"][0]
    order = list(reversed(range(22)))
    category["keypoints"] = [category["keypoints"][i] for i in order]
    for annotation in document["annotations"]:
        if annotation["category_id"] == category["id"]:
            triples = [annotation["keypoints"][3 * i : 3 * i + 3] for i in range(22)]
            annotation["keypoints"] = [v for i in order for v in triples[i]]
    shuffled = labels.with_name("shuffled.json")
    shuffled.write_text(json.dumps(document))
    original, reordered = (
        load_coco_keypoints(labels, images, REGISTRY),
        load_coco_keypoints(shuffled, images, REGISTRY),
    )
    # Each image keeps every one of its robots, in the file's order, whatever the keypoint order;
    # the unshuffled file lists each category's keypoints as the registry does.
    pristine = json.loads(labels.read_text())
    class_of = {c["id"]: REGISTRY.by_name(c["name"]).class_id for c in pristine["categories"]}
    for c in pristine["categories"]:
        assert c["keypoints"] == REGISTRY.robot_types[class_of[c["id"]]].keypoint_names
    per_image = {
        image["id"]: [
            a for a in pristine["annotations"] if a["image_id"] == image["id"] and not a["iscrowd"]
        ]
        for image in pristine["images"]
    }
    assert [i.path for i in original] == [images / i["file_name"] for i in pristine["images"]]
    assert [i.path for i in reordered] == [i.path for i in original]
    assert [len(i.robots) for i in original] == [
        len(per_image[i["id"]]) for i in pristine["images"]
    ]
    assert sum(len(i.robots) for i in original) > 0
    for image, a, b in zip(pristine["images"], original, reordered, strict=True):
        assert len(a.robots) == len(b.robots)
        for annotation, ra, rb in zip(per_image[image["id"]], a.robots, b.robots, strict=True):
            triples = np.reshape(annotation["keypoints"], (22, 3))
            assert ra.class_id == rb.class_id == class_of[annotation["category_id"]]
            np.testing.assert_array_equal(ra.bbox_xywh, annotation["bbox"])
            np.testing.assert_array_equal(ra.keypoints_px, triples[:, :2])
            np.testing.assert_array_equal(ra.visibility, triples[:, 2])
            np.testing.assert_array_equal(rb.keypoints_px, ra.keypoints_px)
            np.testing.assert_array_equal(rb.visibility, ra.visibility)


@pytest.mark.parametrize(
    "edit, problem",
    [
        (lambda d: d["categories"][0].update(name="forklift"), "not a robot type"),
        (
            lambda d: d["categories"][0].update(keypoints=d["categories"][0]["keypoints"][:5]),
            "lacks keypoints",
        ),
        (lambda d: d.pop("annotations"), "no 'annotations' list"),
    ],
)
def test_bad_label_files_are_refused(labelled_set, tmp_path, edit, problem):
    labels, images = labelled_set
    document = json.loads(labels.read_text())
    edit(document)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(document))
    with pytest.raises(ConfigError, match=problem):
        load_coco_keypoints(bad, images, REGISTRY)


def test_eval_scores_a_labelled_set(tiny_onnx, labelled_set, tmp_path):
    labels, images = labelled_set
    report_path = tmp_path / "eval.json"
    assert (
        main(
            [
                "eval",
                "detector",
                "--model",
                str(tiny_onnx),
                "--coco",
                str(labels),
                "--images",
                str(images),
                "--json",
                str(report_path),
            ]
        )
        == 0
    )
    report = json.loads(report_path.read_text())
    document = json.loads(labels.read_text())
    robots = [a for a in document["annotations"] if not a["iscrowd"]]
    # COCO ignore regions: robots with fewer than 4 labelled keypoints (evaluation/coco_metrics.py).
    slivers = [a for a in robots if sum(v > 0 for v in a["keypoints"][2::3]) < 4]
    assert {k: report[k] for k in ("model", "seeds", "labels", "images", "score_threshold")} == {
        "model": str(tiny_onnx),
        "seeds": [],
        "labels": str(labels),
        "images": 2,
        "score_threshold": 0.01,
    }
    (row,) = report["by_height"].values()
    assert set(report["by_height"]) == {"all"}
    assert row["robots_in_view"] == len(robots) > 0
    assert row["robots_ignored"] == len(slivers)
    for figure in ("keypoint_ap", "keypoint_ap50", "box_ap", "box_ap50"):
        assert row[figure] == -1.0 or 0.0 <= row[figure] <= 1.0, figure  # -1: nothing to score
    # Every detection the service's detector keeps at the 0.01 cut is scored.
    params = DetectorParams(soft_nms=SoftNmsParams(score_threshold=0.01))
    detector = detector_for(load_backend(tiny_onnx, threads=1), params)
    found = [
        detector.detect([cv2.imread(str(images / i["file_name"]))])[0] for i in document["images"]
    ]
    assert row["detections"] == sum(len(f) for f in found)
    assert main(["eval", "detector", "--coco", str(labels)]) == 2  # --images missing


def test_finetune_writes_new_weights_and_keeps_the_input(tiny_weights, labelled_set, tmp_path):
    labels, images = labelled_set
    before, _ = load_model_file(tiny_weights, REGISTRY)
    out = tmp_path / "tuned.pt"
    config = FinetuneConfig(
        weights=tiny_weights,
        labels=labels,
        images=images,
        out=out,
        steps=3,
        batch=2,
        arena_share=0.0,
        crop_height=64,
        crop_width=96,
    )
    FineTuner(config).run()
    after, metadata = load_model_file(out, REGISTRY)
    assert metadata.training.steps == 3
    changed = [
        name
        for name, tensor in after.state_dict().items()
        if tensor.is_floating_point() and not (tensor == before.state_dict()[name]).all()
    ]
    assert changed, "fine-tuning changed no weights"
    with pytest.raises(ConfigError, match="would overwrite"):
        FinetuneConfig(
            weights=tiny_weights, labels=labels, images=images, out=tiny_weights
        ).validate()
