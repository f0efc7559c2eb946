"""Evaluation metrics (OKS sigmas, COCO AP, keypoint error), the eval plan, bench records, CLI."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

from fleetsight.arena.seeds import SeedSplitError
from fleetsight.cli import main
from fleetsight.detector.backends.loading import detector_for, load_backend
from fleetsight.detector.evaluation import detector_eval
from fleetsight.detector.evaluation.bench import BenchTiming, bench_run, time_detector
from fleetsight.detector.evaluation.coco_metrics import CocoAccumulator, keypoint_sigmas
from fleetsight.detector.evaluation.detector_eval import (
    DetectorEvaluation,
    EvaluationPlan,
    markdown_table,
)
from fleetsight.detector.evaluation.keypoint_error import matched_keypoint_errors
from fleetsight.detector.evaluation.sequences import TruthRobot
from fleetsight.proto.messages import Detection
from fleetsight.robots.registry import load_registry

REGISTRY = load_registry()


def robot(class_id: int, x: float, y: float, scale: float = 100.0) -> TruthRobot:
    """A robot whose 22 keypoints are its registry layout seen from above, ~`scale` px per metre."""
    points = REGISTRY.robot_types[class_id].keypoints_xyz()[:, :2] * scale * 3 + [x, y]
    low, high = points.min(axis=0), points.max(axis=0)
    visibility = np.full(22, 2)
    visibility[-2:] = 1  # two occluded keypoints: scored by OKS, ignored by the pixel error
    return TruthRobot(class_id, np.array([*low, *(high - low)]), points, visibility)


def detection_of(truth: TruthRobot, shift_px: float = 0.0, score: float = 0.9) -> Detection:
    x, y, w, h = truth.bbox_xywh
    keypoints = np.concatenate([truth.keypoints_px + [shift_px, 0.0], np.ones((22, 1))], axis=1)
    return Detection(
        class_id=truth.class_id,
        class_name=REGISTRY.class_names[truth.class_id],
        score=score,
        box_xyxy=[x, y, x + w, y + h],
        keypoints=keypoints.tolist(),
    )


def test_sigmas_follow_the_keypoint_geometry():
    for robot_type in REGISTRY.robot_types:
        sigmas = keypoint_sigmas(robot_type)
        assert sigmas.shape == (22,) and np.all(sigmas > 0) and np.all(sigmas < 0.2)
    arm = REGISTRY.robot_types[0]
    sigmas = keypoint_sigmas(arm)
    # Mirror-image keypoints (left/right hubs) have mirror-image neighbourhoods: equal sigmas.
    assert sigmas[arm.keypoint_index("hub_fl")] == pytest.approx(
        sigmas[arm.keypoint_index("hub_fr")]
    )


def test_perfect_detections_score_ap_one_and_misses_lower_it():
    frames = [(robot(0, 100, 100), robot(1, 300, 120)), (robot(2, 200, 200),)]
    perfect, shifted = CocoAccumulator(REGISTRY), CocoAccumulator(REGISTRY)
    for robots in frames:
        perfect.add(robots, [detection_of(r) for r in robots], 640, 480)
        shifted.add(robots, [detection_of(r, shift_px=4.0) for r in robots], 640, 480)
    figures = perfect.figures()
    assert figures.keypoint_ap == pytest.approx(1.0) and figures.box_ap == pytest.approx(1.0)
    worse = shifted.figures()
    assert (
        worse.keypoint_ap < 0.9 and worse.box_ap > 0.9
    )  # a 4 px keypoint shift; boxes barely change


def test_robots_with_too_few_keypoints_in_the_image_are_ignore_regions():
    whole = robot(0, 100, 100)
    sliver = robot(1, 630, 300)
    sliver = TruthRobot(1, sliver.bbox_xywh, sliver.keypoints_px, np.where(np.arange(22) < 3, 2, 0))
    missed, found = CocoAccumulator(REGISTRY), CocoAccumulator(REGISTRY)
    missed.add((whole, sliver), [detection_of(whole)], 640, 480)
    found.add((whole, sliver), [detection_of(whole), detection_of(sliver, score=0.95)], 640, 480)
    assert missed.ignored == found.ignored == 1
    for accumulator in (missed, found):  # neither missing nor finding the sliver changes AP
        figures = accumulator.figures()
        assert figures.box_ap == pytest.approx(1.0) and figures.keypoint_ap == pytest.approx(1.0)


def test_keypoint_error_matches_by_class_and_counts_visible_keypoints_only():
    truth = (robot(0, 100, 100), robot(1, 300, 100))
    errors = matched_keypoint_errors(
        truth, [detection_of(truth[0], shift_px=3.0), detection_of(truth[1], 1.0)]
    )
    assert errors.shape == (40,)
    np.testing.assert_allclose(np.sort(errors), [1.0] * 20 + [3.0] * 20)
    wrong_class = detection_of(truth[0]).model_copy(
        update={"class_id": 2, "class_name": REGISTRY.class_names[2]}
    )
    assert matched_keypoint_errors(truth, [wrong_class]).size == 0


def test_plan_refuses_the_other_seed_range_and_counts_its_frames():
    with pytest.raises(SeedSplitError):
        EvaluationPlan(seeds=(10000, 42))  # 42 is a training seed
    with pytest.raises(SeedSplitError):
        EvaluationPlan(seeds=(10000,), tuning=True)  # tuning takes training seeds only
    with pytest.raises(ValueError, match="frames per sequence must be >= 1"):
        EvaluationPlan(frames_per_sequence=0)
    plan = EvaluationPlan(seeds=(10000, 10001), frames_per_sequence=4)
    assert plan.heights_m == (0.5, 1.5, 2.5)
    assert plan.total_frames == 2 * 3 * 4  # seeds x heights x frames
    assert EvaluationPlan(seeds=(1, 2, 3), tuning=True).total_frames == 3 * 3 * 12


class _SeedMarkedDetector:
    """Perfect detections on frames whose first pixel is 0 (seed 10000's), shifted ones else."""

    def __init__(self, truths: dict[int, tuple[TruthRobot, ...]]) -> None:
        self.truths = truths

    def detect(self, images: list[np.ndarray]) -> list[list[Detection]]:
        mark = int(images[0][0, 0, 0])
        shift = 0.0 if mark == 0 else 6.0
        return [[detection_of(r, shift_px=shift) for r in self.truths[mark]]]


def test_the_report_scores_each_seed_on_its_own_and_all_seeds_together(monkeypatch):
    truths = {0: (robot(0, 100, 100), robot(1, 300, 120)), 1: (robot(2, 200, 200),)}

    def frames(seed: int, height_m: float, count: int):
        mark = seed - 10000
        image = np.full((480, 640, 3), mark, dtype=np.uint8)
        for _ in range(count):
            yield SimpleNamespace(image_bgr=image, robots=truths[mark])

    monkeypatch.setattr(detector_eval, "evaluation_frames", frames)
    plan = EvaluationPlan(seeds=(10000, 10001), heights_m=(1.5,), frames_per_sequence=2)
    report = DetectorEvaluation(_SeedMarkedDetector(truths), plan, REGISTRY).run("stub")
    assert list(report["by_seed"]) == ["10000", "10001"]
    good, shifted = report["by_seed"]["10000"]["1.5"], report["by_seed"]["10001"]["1.5"]
    pooled = report["by_height"]["1.5"]
    assert good["keypoint_ap"] == pytest.approx(1.0) and shifted["keypoint_ap"] < 0.9
    assert shifted["keypoint_ap"] < pooled["keypoint_ap"] < good["keypoint_ap"]
    assert (good["robots_in_view"], shifted["robots_in_view"], pooled["robots_in_view"]) == (
        4,
        2,
        6,
    )
    table = markdown_table(report)
    assert "Per seed:" in table and "| 10001 | 1.5 |" in table


def test_bench_timing_stops_at_its_budget_but_not_before_ten_calls(tiny_onnx):
    detector = detector_for(load_backend(tiny_onnx, threads=1))
    calls = 0
    detect = detector.detect

    def counted(images):
        nonlocal calls
        calls += 1
        return detect(images)

    detector.detect = counted  # type: ignore[method-assign]
    ticks = iter(np.arange(0.0, 100.0, 0.01))  # every clock read advances 10 ms
    frame = np.zeros((48, 64, 3), dtype=np.uint8)
    timings = time_detector(
        detector, frame, iterations=3, warmup=1, clock=lambda: float(next(ticks))
    )
    np.testing.assert_allclose(timings, [10.0, 10.0, 10.0])
    assert calls == 1 + 3  # the warm-up call is not timed
    budgeted = time_detector(
        detector, frame, iterations=50, warmup=0, budget_s=0.05, clock=lambda: float(next(ticks))
    )
    assert len(budgeted) == 10  # the budget is spent after 5 calls, but 10 are the minimum


def test_a_bench_run_reports_what_ran(tiny_onnx):
    detector = detector_for(load_backend(tiny_onnx, threads=1))
    frame = np.zeros((48, 64, 3), dtype=np.uint8)
    run = bench_run("tiny", detector, "64x48", frame, 2, BenchTiming(iterations=3, warmup=0))
    assert run.iterations == 3 and 0.0 < run.median_ms <= run.p90_ms
    record = run.to_dict()
    timed = {key: record.pop(key) for key in ("median_ms", "p90_ms")}
    assert timed == {"median_ms": run.median_ms, "p90_ms": run.p90_ms}
    assert record == {
        "model": "tiny",
        "backend": "onnx",
        "format": "fleetsight",
        "frame": "64x48",
        "input": "96x64",  # W x H of the tiny net's 64x96 input
        "threads": 2,
        "iterations": 3,
        "refiner": True,  # behind our own ONNX export, its refiner export beside it
        "detections": len(detector.detect([frame])[0]),
    }


def test_export_and_eval_commands_end_to_end(tiny_weights, tmp_path, capsys):
    onnx_path = tmp_path / "cli.onnx"
    assert (
        main(
            ["export", "detector", "--onnx", "--model", str(tiny_weights), "--out", str(onnx_path)]
        )
        == 0
    )
    report_path = tmp_path / "eval.json"
    assert (
        main(
            [
                "eval",
                "detector",
                "--model",
                str(onnx_path),
                "--seeds",
                "10003",
                "--frames",
                "1",
                "--threads",
                "1",
                "--json",
                str(report_path),
            ]
        )
        == 0
    )
    report = json.loads(report_path.read_text())
    assert report["model"] == str(onnx_path) and report["seeds"] == [10003]
    assert set(report["by_height"]) == {"0.5", "1.5", "2.5"}
    assert report["by_seed"] == {"10003": report["by_height"]}  # one seed: its figures are all
    for row in report["by_height"].values():
        assert {"keypoint_ap", "keypoint_ap50", "box_ap", "box_ap50", "keypoint_error_px"} <= set(
            row
        )
    assert "| camera height (m) |" in capsys.readouterr().out
    assert (
        main(["eval", "detector", "--model", str(onnx_path), "--seeds", "5"]) == 2
    )  # a training seed


def test_eval_keeps_detections_down_to_its_score_threshold_and_says_which(tmp_path, capsys):
    report_path = (
        tmp_path / "eval.json"
    )  # the shipped weights: a random net detects nothing at any threshold
    common = [
        "eval",
        "detector",
        "--seeds",
        "10003",
        "--frames",
        "1",
        "--threads",
        "1",
        "--json",
        str(report_path),
    ]
    assert main(common) == 0
    report = json.loads(report_path.read_text())
    assert report["score_threshold"] == 0.01  # the whole ranked list, as COCO scores it
    assert sum(row["detections"] for row in report["by_height"].values()) > 0
    assert main(common + ["--score-threshold", "1.0"]) == 0
    report = json.loads(report_path.read_text())
    assert report["score_threshold"] == 1.0
    assert all(row["detections"] == 0 for row in report["by_height"].values())
    assert main(["eval", "detector", "--score-threshold", "1.5"]) == 2
    assert "--score-threshold 1.5: must lie in [0, 1]" in capsys.readouterr().err


def test_bench_times_a_users_ultralytics_model_with_its_map_beside_ours(
    tiny_ultralytics_bare, tmp_path
):
    """The map reaches the user's model (a bare export without one is refused: ambiguous layout)."""
    map_path = tmp_path / "map.json"
    map_path.write_text(json.dumps({"class_names": ["mecanum_arm", "mecanum_standard"]}))
    out = tmp_path / "bench.json"
    assert (
        main(
            [
                "bench",
                "detector",
                "--model",
                str(tiny_ultralytics_bare),
                "--model-map",
                str(map_path),
                "--no-reference",
                "--iterations",
                "1",
                "--warmup",
                "0",
                "--threads",
                "1",
                "--json",
                str(out),
            ]
        )
        == 0
    )
    runs = json.loads(out.read_text())["runs"]
    assert {(r["model"], r["format"]) for r in runs} == {
        ("keypointnet_small.pt", "fleetsight"),
        ("keypointnet_small.pt (ONNX export)", "fleetsight"),
        ("bare.onnx", "ultralytics"),
    }
    assert len(runs) == 6 and not any(r["refiner"] for r in runs if r["format"] == "ultralytics")


def test_the_flip_test_needs_the_refiner(capsys):
    assert main(["eval", "detector", "--no-refiner", "--refiner-flip-test"]) == 2
    assert "--refiner-flip-test needs the refiner" in capsys.readouterr().err


def test_the_detector_setting_refuses_a_flip_test_without_refiner():
    from pydantic import ValidationError

    from fleetsight.detector.settings import NetworkDetectorSettings

    with pytest.raises(ValidationError, match="refiner_flip_test is set but refiner is false"):
        NetworkDetectorSettings(refiner=False, refiner_flip_test=True)
    # Left unset, the flip test follows the refiner: switching the refiner off alone is fine.
    assert NetworkDetectorSettings(refiner=False).refiner_flip_test is None
    assert NetworkDetectorSettings(refiner=False, refiner_flip_test=False).refiner is False


@pytest.mark.parametrize(
    "arguments, message",
    [
        (["--tuning-seeds", "10000"], "reserved for evaluation"),
        (["--seeds", "10000", "--tuning-seeds", "1"], "not both"),
    ],
)
def test_tuning_seeds_are_training_seeds_and_exclusive(arguments, message, capsys):
    assert main(["eval", "detector", *arguments]) == 2
    assert message in capsys.readouterr().err
