"""`eval pose`'s tails: median / p95 / p99 / max per axis, the gross-error count, per seed, the
error-distribution plot."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fleetsight.cli import main
from fleetsight.pose.evaluation.evaluate import evaluate_pose
from fleetsight.pose.evaluation.metrics import AXES, ErrorSummary, is_gross_error
from fleetsight.pose.evaluation.report import markdown_tables, summarize, summarize_by_seed
from fleetsight.pose.evaluation.scenarios import PoseRecord


def _row(position_m: float, angle_deg: float) -> np.ndarray:
    return np.array([position_m, 0.0, 0.0, angle_deg, 0.0, 0.0])


def test_hand_made_errors_give_their_median_p95_max_and_gross_count():
    # x errors 1..20 mm; roll 0.5 deg except one flipped solve (178 deg); one 6 cm position error.
    rows = [_row(i / 1000.0, 0.5) for i in range(1, 21)]
    rows[3] = _row(0.004, 178.0)
    rows[7] = _row(0.060, 0.5)
    summary = ErrorSummary()
    for row in rows:
        summary.add(row)
    summary.add(None)
    document = summary.as_dict()
    x = sorted(r[0] for r in rows)  # 1..20 mm with 8 mm replaced by 60 mm
    # Linear interpolation between order statistics, written out by hand.
    median = (x[9] + x[10]) / 2
    rank95 = 0.95 * (len(x) - 1)  # 18.05
    p95 = x[18] + (rank95 - 18) * (x[19] - x[18])
    assert document["median_abs_error"]["x_m"] == pytest.approx(median)
    assert document["p95_abs_error"]["x_m"] == pytest.approx(p95)
    assert document["max_abs_error"]["x_m"] == pytest.approx(0.060)
    assert document["max_abs_error"]["roll_deg"] == pytest.approx(178.0)
    assert document["median_abs_error"]["roll_deg"] == pytest.approx(0.5)
    assert document["mean_abs_error"]["x_m"] == pytest.approx(sum(x) / 20)
    assert document["gross_errors"] == 2
    assert (document["poses"], document["missed"]) == (20, 1)
    assert set(document["p99_abs_error"]) == set(AXES)


def test_gross_errors_published_without_the_unreliable_flag_are_counted_apart():
    summary = ErrorSummary()
    summary.add(_row(0.001, 0.5))
    summary.add(_row(0.001, 178.0), unreliable=True)  # a flip the estimator flagged
    summary.add(_row(0.080, 0.5))  # a gross error published as a plain pose
    summary.add(_row(0.001, 0.4), unreliable=True)  # flagged, but right
    document = summary.as_dict()
    assert document["gross_errors"] == 2
    assert document["gross_errors_unflagged"] == 1
    assert document["unreliable"] == 2


def test_gross_error_is_over_5_cm_of_position_or_over_10_degrees_on_any_axis():
    assert not is_gross_error(np.array([0.03, 0.03, 0.02, 9.9, 9.9, 9.9]))  # 4.7 cm, < 10 deg
    assert is_gross_error(np.array([0.03, 0.03, 0.03, 0.0, 0.0, 0.0]))  # 5.2 cm euclidean
    assert is_gross_error(np.array([0.0, 0.0, 0.0, 0.0, 0.0, 10.5]))  # yaw alone


def test_an_empty_summary_has_no_statistics_and_no_gross_errors():
    document = ErrorSummary(missed=3).as_dict()
    assert document["median_abs_error"]["x_m"] is None and document["gross_errors"] == 0
    assert (document["poses"], document["missed"]) == (0, 3)


def _record(seed: int, height: float, errors: np.ndarray | None) -> PoseRecord:
    return PoseRecord(
        "circle", height, seed, 0, 0.0, 0, errors, None if errors is not None else "x"
    )


def test_per_seed_layout_is_seed_then_height_then_variant_and_pools_into_by_height():
    records = {
        "detector": [
            _record(10000, 1.5, _row(0.001, 0.2)),
            _record(10000, 1.5, _row(0.002, 0.3)),
            _record(10001, 1.5, _row(0.003, 170.0)),
            _record(10001, 0.5, None),
        ]
    }
    by_seed = summarize_by_seed(records)
    assert list(by_seed) == ["10000", "10001"]
    assert by_seed["10000"]["1.5"]["detector"]["poses"] == 2
    assert by_seed["10000"]["1.5"]["detector"]["gross_errors"] == 0
    assert by_seed["10001"]["1.5"]["detector"]["gross_errors"] == 1
    assert by_seed["10001"]["0.5"]["detector"]["missed"] == 1
    assert "0.5" not in by_seed["10000"]
    pooled = summarize(records)["1.5"]["detector"]
    assert (pooled["poses"], pooled["gross_errors"]) == (3, 1)
    assert pooled["median_abs_error"]["x_m"] == pytest.approx(0.002)
    text = markdown_tables(summarize(records), "detector", by_seed)
    assert "| 10001 | 1.5 |" in text and "gross errors" in text and "median" in text


def test_a_tiny_run_reports_the_tails_of_its_own_per_pose_errors():
    document, records = evaluate_pose(
        seeds=[10000], variants=["true_keypoints_1px"], frames=6, stride=3, heights=(1.5,)
    )
    errors = np.array([r.errors for r in records["true_keypoints_1px"] if r.errors is not None])
    summary = document["by_height"]["1.5"]["true_keypoints_1px"]
    assert summary["poses"] == len(errors) > 0
    for column, axis in enumerate(AXES):
        values = np.sort(errors[:, column])
        assert summary["median_abs_error"][axis] == pytest.approx(
            float(np.median(values)), abs=1e-6
        )
        assert summary["max_abs_error"][axis] == pytest.approx(float(values[-1]), abs=1e-6)
    gross = sum(np.linalg.norm(row[:3]) > 0.05 or bool((row[3:] > 10.0).any()) for row in errors)
    assert summary["gross_errors"] == gross
    flagged = [r for r in records["true_keypoints_1px"] if r.errors is not None and r.unreliable]
    assert summary["unreliable"] == len(flagged)
    unflagged = [
        r.errors for r in records["true_keypoints_1px"] if r.errors is not None and not r.unreliable
    ]
    assert summary["gross_errors_unflagged"] == sum(
        np.linalg.norm(row[:3]) > 0.05 or bool((row[3:] > 10.0).any()) for row in unflagged
    )
    assert document["by_seed"]["10000"]["1.5"]["true_keypoints_1px"] == summary


def test_eval_pose_cli_writes_the_json_tails_and_the_distribution_png(tmp_path, capsys):
    report, plot = tmp_path / "pose.json", tmp_path / "pose.png"
    arguments = ["eval", "pose", "--seeds", "10000", "--variants", "true_keypoints_1px"]
    arguments += ["--frames", "3", "--stride", "3", "--json", str(report), "--plot", str(plot)]
    assert main(arguments) == 0
    document = json.loads(report.read_text())
    row = document["by_seed"]["10000"]["1.5"]["true_keypoints_1px"]
    for key in ("median_abs_error", "p95_abs_error", "p99_abs_error", "max_abs_error"):
        assert set(row[key]) == set(AXES)
    assert {"gross_errors", "gross_errors_unflagged", "unreliable", "poses", "missed"} <= set(row)
    assert "mean_abs_error" in row
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / "pose_over_time.png").read_bytes()[:4] == b"\x89PNG"
    output = capsys.readouterr().out
    assert "(per seed)" in output and "gross errors" in output and "unflagged" in output


def test_eval_pose_takes_tuning_seeds_and_keeps_evaluation_seeds_apart(tmp_path):
    from fleetsight.arena.seeds import SeedSplitError

    report = tmp_path / "tuning.json"
    arguments = ["eval", "pose", "--tuning-seeds", "7", "--variants", "true_keypoints_1px"]
    assert main([*arguments, "--frames", "3", "--stride", "3", "--json", str(report)]) == 0
    assert json.loads(report.read_text())["seeds"] == [7]
    with pytest.raises(SeedSplitError):
        evaluate_pose(seeds=[7], variants=["true_keypoints_1px"], frames=3, heights=(1.5,))
    with pytest.raises(SeedSplitError):
        evaluate_pose(
            seeds=[10000], variants=["true_keypoints_1px"], frames=3, heights=(1.5,), tuning=True
        )


def test_eval_pose_under_the_fast_profile_exports_once_and_agrees_with_torch(tmp_path, monkeypatch):
    from fleetsight.detector.onnx_cache import CACHE_ENV

    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "cache"))
    arguments = ["eval", "pose", "--tuning-seeds", "7", "--variants", "detector"]
    arguments += ["--frames", "3", "--stride", "3"]
    documents = {}
    for profile in ("accurate", "fast"):
        report = tmp_path / f"{profile}.json"
        assert main([*arguments, "--profile", profile, "--json", str(report)]) == 0
        documents[profile] = json.loads(report.read_text())["by_height"]["1.5"]["detector"]
    # fast reads the shipped weights' export, written into the cache by this run.
    assert sorted(p.suffix for p in (tmp_path / "cache").rglob("*.onnx"))
    torch_row, onnx_row = documents["accurate"], documents["fast"]
    assert (onnx_row["poses"], onnx_row["missed"]) == (torch_row["poses"], torch_row["missed"])
    for axis, error in torch_row["mean_abs_error"].items():
        assert onnx_row["mean_abs_error"][axis] == pytest.approx(error, abs=1e-3), axis


def test_eval_pose_refuses_a_profile_with_a_model(capsys):
    assert main(["eval", "pose", "--profile", "fast", "--model", "x.pt", "--frames", "3"]) != 0
    assert "--profile fast chooses the detector itself; drop --model" in capsys.readouterr().err
