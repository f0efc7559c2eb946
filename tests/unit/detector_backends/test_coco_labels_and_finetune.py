"""A lab's own COCO-keypoint labels: reading them, scoring them, fine-tuning on them."""

from __future__ import annotations

import json

import pytest

from fleetsight.cli import main
from fleetsight.common.errors import ConfigError
from fleetsight.detector.finetune.coco_labels import load_coco_keypoints
from fleetsight.detector.finetune.loop import FinetuneConfig, FineTuner
from fleetsight.detector.model_file import load_model_file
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
    # Shuffle one category's keypoint list (and its annotations' triples) the way another tool might order them.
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
    assert len(original) == 2 and sum(len(i.robots) for i in original) > 0
    for a, b in zip(original, reordered):
        for ra, rb in zip(a.robots, b.robots):
            assert (ra.keypoints_px == rb.keypoints_px).all() and (
                ra.visibility == rb.visibility
            ).all()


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
    assert report["images"] == 2 and set(report["by_height"]) == {"all"}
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
