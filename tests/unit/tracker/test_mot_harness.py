"""The MOT harness on tiny hand-made sequences whose scores are worked out by hand."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from fleetsight.cli import main
from fleetsight.tracker.evaluation.mot import (
    DatasetError,
    apply_protocol,
    read_sequence,
    read_sequences,
)
from fleetsight.tracker.evaluation.scoring import score

# One pedestrian walking right for 4 frames (MOT17 columns: flag 1, class 1, visibility 1).
GT = [[f, 1, 100 + 10 * f, 50, 40, 100, 1, 1, 1.0] for f in range(1, 5)]


def write_sequence(
    root: Path, name: str = "TINY-01", gt=GT, length: int = 4, detections=None
) -> Path:
    folder = root / name
    (folder / "gt").mkdir(parents=True)
    (folder / "det").mkdir()
    (folder / "seqinfo.ini").write_text(
        f"[Sequence]\nname={name}\nimDir=img1\nframeRate=10\nseqLength={length}\nimWidth=640\nimHeight=480\nimExt=.jpg\n"
    )
    np.savetxt(folder / "gt" / "gt.txt", np.array(gt), fmt="%g", delimiter=",")
    rows = (
        detections if detections is not None else [[r[0], -1, *r[2:6], 0.9, -1, -1, -1] for r in gt]
    )
    np.savetxt(folder / "det" / "det_noise.txt", np.array(rows), fmt="%g", delimiter=",")
    return folder


def output_with_ids(ids):
    return np.array(
        [[r[0], track_id, *r[2:6]] for r, track_id in zip(GT, ids, strict=True)], dtype=float
    )


def test_perfect_tracks_score_100(tmp_path):
    sequence = read_sequence(write_sequence(tmp_path), "det_noise")
    metrics = score([sequence], {sequence.name: output_with_ids([7, 7, 7, 7])})
    for name in ("HOTA", "DetA", "AssA", "IDF1", "MOTA"):
        assert metrics[name] == pytest.approx(100.0)
    assert metrics["IDSW"] == 0


def test_one_id_switch_halfway_has_the_hand_computed_scores(tmp_path):
    sequence = read_sequence(write_sequence(tmp_path), "det_noise")
    metrics = score([sequence], {sequence.name: output_with_ids([1, 1, 2, 2])})
    # MOTA = 1 - (FN + FP + IDSW) / GT = 1 - 1/4; IDF1 = 2 IDTP / (2 IDTP + IDFN + IDFP) = 4/8;
    # every detection is exact so DetA = 1; each match's AssA = TPA / (TPA + FNA + FPA) = 2/4.
    assert metrics["MOTA"] == pytest.approx(75.0)
    assert metrics["IDSW"] == 1
    assert metrics["IDF1"] == pytest.approx(50.0)
    assert metrics["DetA"] == pytest.approx(100.0)
    assert metrics["AssA"] == pytest.approx(50.0)
    assert metrics["HOTA"] == pytest.approx(100 * math.sqrt(0.5))


def test_a_missed_frame_costs_a_quarter_of_mota(tmp_path):
    sequence = read_sequence(write_sequence(tmp_path), "det_noise")
    metrics = score([sequence], {sequence.name: output_with_ids([3, 3, 3, 3])[[0, 1, 3]]})
    assert metrics["MOTA"] == pytest.approx(75.0) and metrics["IDSW"] == 0


def test_val_half_and_gaps_keep_renumber_and_slow_down(tmp_path):
    gt = [[f, 1, 10 * f, 0, 10, 10, 1, 1, 1.0] for f in range(1, 11)]
    sequence = read_sequence(write_sequence(tmp_path, gt=gt, length=10), "det_noise")
    half = apply_protocol(sequence, "val-half", 2)  # frames 6, 8, 10 -> 1, 2, 3
    assert half.length == 3 and half.frame_rate == 5.0
    np.testing.assert_array_equal(half.gt[:, 0], [1, 2, 3])
    np.testing.assert_array_equal(half.gt[:, 2], [60, 80, 100])
    np.testing.assert_array_equal(half.detections[:, 0], [1, 2, 3])
    train = apply_protocol(sequence, "train-half", 1)
    assert train.length == 5 and train.gt[:, 0].max() == 5


def test_speedup_keeps_every_kth_frame_renumbered_at_the_original_frame_rate(tmp_path):
    gt = [[f, 1, 10 * f, 0, 10, 10, 1, 1, 1.0] for f in range(1, 13)]
    detections = [[f, -1, 10 * f + 1, 0, 10, 10, 0.9] for f in range(1, 13)]
    sequence = read_sequence(
        write_sequence(tmp_path, gt=gt, length=12, detections=detections), "det_noise"
    )
    fast = apply_protocol(sequence, "all", 1, speedup=3)  # frames 1, 4, 7, 10 -> 1..4
    assert fast.length == 4 and fast.frame_rate == 10.0  # 4 frames, still 10 fps
    np.testing.assert_array_equal(fast.gt[:, 0], [1, 2, 3, 4])
    np.testing.assert_array_equal(fast.gt[:, 2], [10, 40, 70, 100])
    np.testing.assert_array_equal(fast.detections[:, 0], [1, 2, 3, 4])
    np.testing.assert_array_equal(fast.detections[:, 2], [11, 41, 71, 101])
    # The gap applies after the speed-up: every 2nd of 1, 4, 7, 10 -> 1, 7, at 10 / 2 fps.
    gapped = apply_protocol(sequence, "all", 2, speedup=3)
    assert gapped.length == 2 and gapped.frame_rate == 5.0
    np.testing.assert_array_equal(gapped.gt[:, 0], [1, 2])
    np.testing.assert_array_equal(gapped.gt[:, 2], [10, 70])
    np.testing.assert_array_equal(gapped.detections[:, 2], [11, 71])
    # Within a split: val-half is frames 7..12, sped up by 2 -> 7, 9, 11.
    half = apply_protocol(sequence, "val-half", 1, speedup=2)
    assert half.length == 3 and half.frame_rate == 10.0
    np.testing.assert_array_equal(half.gt[:, 2], [70, 90, 110])
    np.testing.assert_array_equal(half.detections[:, 0], [1, 2, 3])
    # Speed-up 1 is today's protocol.
    np.testing.assert_array_equal(
        apply_protocol(sequence, "all", 2, speedup=1).gt, apply_protocol(sequence, "all", 2).gt
    )


@pytest.mark.parametrize(
    "split, gap, speedup, message",
    [
        ("val", 1, 1, "unknown split"),
        ("all", 0, 1, "gap must be a positive"),
        ("all", 1, 0, "speedup must be a positive"),
    ],
)
def test_bad_protocol_arguments_are_refused(tmp_path, split, gap, speedup, message):
    sequence = read_sequence(write_sequence(tmp_path), "det_noise")
    with pytest.raises(DatasetError, match=message):
        apply_protocol(sequence, split, gap, speedup)


def test_missing_files_are_named(tmp_path):
    with pytest.raises(DatasetError, match="no sequence"):
        read_sequences(tmp_path, "det_noise")
    write_sequence(tmp_path)
    with pytest.raises(DatasetError, match="det_frcnn.txt"):
        read_sequences(tmp_path, "det_frcnn")


def test_cli_scores_our_tracker_and_writes_the_issue_json(tmp_path, capsys):
    gt = [
        [f, i, 50 + 200 * i + 3 * f, 100, 40, 100, 1, 1, 1.0] for f in range(1, 31) for i in (1, 2)
    ]
    write_sequence(tmp_path / "data", gt=gt, length=30)
    out = tmp_path / "out" / "result.json"
    assert (
        main(
            [
                "eval",
                "tracking",
                "--data",
                str(tmp_path / "data"),
                "--gaps",
                "1,2",
                "--json",
                str(out),
            ]
        )
        == 0
    )
    document = json.loads(out.read_text())
    assert {key: document[key] for key in ("tracker", "data", "det", "split")} == {
        "tracker": "deepsort",
        "data": str(tmp_path / "data"),
        "det": "det_noise",
        "split": "all",
    }
    assert set(document) == {"tracker", "data", "det", "split", "speedup", "gaps"}
    assert document["speedup"] == 1
    # Perfect detections of two well-separated walkers at constant speed: no ID switch, no false
    # positive, and only each track's first frame (tentative until n_init = 2 hits) is missed.
    # Gap 1: 30 frames x 2 walkers, 58 of 60 found: MOTA = 58/60, IDF1 = 2*58 / (2*58 + 2),
    # DetA = 58/60, AssA = 29/30 (each track misses its walker once), HOTA = sqrt(DetA * AssA).
    # Gap 2: 15 frames, 28 of 30 found, likewise.
    for gap, frames, found in (("1", 30, 58), ("2", 15, 28)):
        scores, total = document["gaps"][gap], 2 * frames
        assert set(scores) == {
            "HOTA",
            "DetA",
            "AssA",
            "IDF1",
            "MOTA",
            "IDSW",
            "sequences",
            "frames",
        }
        assert (scores["IDSW"], scores["sequences"], scores["frames"]) == (0, 1, frames)
        assert scores["MOTA"] == pytest.approx(100 * found / total)
        assert scores["IDF1"] == pytest.approx(100 * 2 * found / (2 * found + total - found))
        assert scores["DetA"] == pytest.approx(100 * found / total)
        assert scores["AssA"] == pytest.approx(100 * (frames - 1) / frames)
        assert scores["HOTA"] == pytest.approx(math.sqrt(scores["DetA"] * scores["AssA"]))
    assert set(document["gaps"]) == {"1", "2"}
    assert out.with_suffix(".png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "| deepsort | 1 | 96.7 | 96.7 | 96.7 | 98.3 | 96.7 | 0 |" in capsys.readouterr().out


def test_cli_speedup_is_recorded_and_combines_with_gaps(tmp_path, capsys):
    gt = [
        [f, i, 50 + 200 * i + 3 * f, 100, 40, 100, 1, 1, 1.0] for f in range(1, 31) for i in (1, 2)
    ]
    write_sequence(tmp_path / "data", gt=gt, length=30)
    out = tmp_path / "fast.json"
    arguments = ["--data", str(tmp_path / "data"), "--gaps", "1,5", "--speedup", "2"]
    assert main(["eval", "tracking", *arguments, "--json", str(out)]) == 0
    document = json.loads(out.read_text())
    assert document["speedup"] == 2 and "scenario" not in document
    # 30 frames played twice as fast: 15 frames at n = 1, then every 5th of those: 3.
    assert (document["gaps"]["1"]["frames"], document["gaps"]["5"]["frames"]) == (15, 3)
    assert "speedup 2" in capsys.readouterr().out


@pytest.mark.parametrize(
    "arguments, message",
    [
        (["--speedup", "0"], "--speedup must be an integer >= 1"),
        (["--arena", "--speedup", "2"], "--scenario fast"),
        (["--data", ".", "--scenario", "fast"], "give it with --arena"),
        (
            ["--arena", "--seeds", "10000", "--model", "/nonexistent/weights.pt"],
            "/nonexistent/weights.pt",
        ),
        (["--arena", "--seeds", "5"], "training seed"),
        (["--arena", "--tuning-seeds", "10100"], "reserved for evaluation"),
        (["--arena", "--seeds", "10100", "--tuning-seeds", "3"], "not both"),
        (["--gaps", "0"], "integers >= 1"),
        ([], "needs --data"),
    ],
)
def test_cli_refusals_say_why(arguments, message, capsys):
    assert main(["eval", "tracking", *arguments]) == 2
    assert message in capsys.readouterr().err


@pytest.mark.parametrize(
    "columns, labelled",
    [
        ([1, 1.0], True),
        ([7, 0.4], True),
        ([-1, -1], False),
        ([4.3463, 22.763], False),
        ([1, 3.5], False),
    ],
)
def test_mot15_style_gt_is_told_apart_from_class_labelled_gt(tmp_path, columns, labelled):
    gt = [[1, 1, 10, 10, 5, 5, 1, *columns]]
    assert (
        read_sequence(write_sequence(tmp_path, gt=gt, length=1), "det_noise").has_class_labels
        is labelled
    )


def test_bench_tracker_writes_runs(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert (
        main(
            [
                "bench",
                "tracker",
                "--objects",
                "5",
                "--frames",
                "3",
                "--trackers",
                "deepsort",
                "--json",
                str(out),
            ]
        )
        == 0
    )
    runs = json.loads(out.read_text())["runs"]
    assert [(r["tracker"], r["objects"]) for r in runs] == [("deepsort", 5)]
    assert 0 < runs[0]["median_ms"] <= runs[0]["p90_ms"]
    assert main(["bench", "tracker", "--trackers", "nobody"]) == 2


def test_arena_scenarios_default_is_todays_scene_and_fast_is_the_erratic_motion():
    from fleetsight.arena.settings import FAST_ERRATIC_MOTION, ArenaConfig
    from fleetsight.tracker.evaluation.arena import arena_config
    from fleetsight.tracker.evaluation.report import as_document

    assert arena_config(10100) == {
        "seed": 10100,
        "fps": 30.0,
        "camera": {"height_m": 2.0},
        "motion": {
            "mode": "formation",
            "robots": 5,
            "formation": {"leader_path": "figure_eight", "path_scale": 0.5},
        },
    }
    fast = ArenaConfig(**arena_config(10100, "fast"))
    assert fast.motion == FAST_ERRATIC_MOTION and fast.camera.height_m == 2.0
    with pytest.raises(ValueError, match="unknown arena scenario"):
        arena_config(10100, "slow")
    document = as_document("deepsort", "arena", "network", "all", [], scenario="fast")
    assert (document["scenario"], document["speedup"]) == ("fast", 1)
