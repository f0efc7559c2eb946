"""Exporters: COCO loads in pycocotools (AP 1.0 on itself), MOT scores perfectly in TrackEval,
poses."""

from __future__ import annotations

import contextlib
import io
import json

import numpy as np
import pytest

from fleetsight.arena.camera import Camera
from fleetsight.arena.export import DEFAULT_OKS_SIGMA, ExportFolderError, export_sequence
from fleetsight.arena.seeds import SeedSplitError
from fleetsight.arena.settings import ExportSettings


@pytest.fixture(scope="module")
def sequence(tmp_path_factory):
    out = tmp_path_factory.mktemp("export") / "FS-arena-0001"
    summary = export_sequence(
        out, ExportSettings(robots=4, frames=8, height_m=1.5, fps=30, seed=11, write_depth=True)
    )
    return out, summary


def test_layout(sequence):
    out, summary = sequence
    coco = json.loads((out / "annotations_coco.json").read_text())
    gt_rows = (out / "gt" / "gt.txt").read_text().splitlines()
    assert summary == {
        "out_dir": str(out),
        "frames": 8,
        "fps": 30.0,
        "annotations": len(coco["annotations"]),
        "mot_rows": len(gt_rows),
    }
    assert summary["annotations"] > 0 and len(coco["images"]) == 8
    assert (
        len(list((out / "img1").glob("*.png"))) == 8
        and len(list((out / "depth").glob("*.png"))) == 8
    )
    assert "seqLength=8" in (out / "seqinfo.ini").read_text()
    camera = Camera.from_dict(json.loads((out / "camera.json").read_text()))
    assert (camera.width, camera.height) == (640, 480)
    np.testing.assert_allclose(camera.centre_world, [0.0, 0.0, 1.5])
    record = json.loads((out / "sequence.json").read_text())
    assert (record["purpose"], record["seed"], record["keyframe_every"]) == ("training", 11, 1)
    assert (
        record["config"]["motion"]["robots"] == 4 and record["config"]["render"]["depth"]["enabled"]
    )


def test_coco_loads_and_scores_perfectly_against_itself(sequence):
    pytest.importorskip("pycocotools")
    from pycocotools.coco import COCO
    from pycocotools.cocoeval import COCOeval

    out, _ = sequence
    with contextlib.redirect_stdout(io.StringIO()):
        truth = COCO(str(out / "annotations_coco.json"))
        annotations = [a for a in truth.dataset["annotations"] if a["num_keypoints"] > 0]
        results = [
            {
                "image_id": a["image_id"],
                "category_id": a["category_id"],
                "keypoints": a["keypoints"],
                "score": 1.0,
            }
            for a in annotations
        ]
        evaluation = COCOeval(truth, truth.loadRes(results), "keypoints")
        # As the README says to: the constant itself is what pycocotools takes.
        evaluation.params.kpt_oks_sigmas = DEFAULT_OKS_SIGMA
        evaluation.evaluate()
        evaluation.accumulate()
        evaluation.summarize()
    assert evaluation.stats[0] == pytest.approx(1.0)
    category = truth.loadCats(truth.getCatIds())[0]
    assert len(category["keypoints"]) == 22 and min(min(e) for e in category["skeleton"]) >= 1
    for category in truth.loadCats(truth.getCatIds()):
        assert DEFAULT_OKS_SIGMA.shape == (len(category["keypoints"]),)
    assert not DEFAULT_OKS_SIGMA.flags.writeable  # shared: a caller cannot change it for others


def test_mot_scores_perfectly_in_trackeval(sequence, tmp_path, monkeypatch):
    trackeval = pytest.importorskip("trackeval")
    # Old trackeval releases use aliases numpy 2 removed; patched for this test only.
    for alias, value in {"float": float, "int": int, "bool": bool}.items():
        monkeypatch.setattr(np, alias, value, raising=False)
    out, _ = sequence
    tracker_data = tmp_path / "trackers" / "self" / "data"
    tracker_data.mkdir(parents=True)
    rows = [line.split(",") for line in (out / "gt" / "gt.txt").read_text().splitlines()]
    (tracker_data / f"{out.name}.txt").write_text(
        "".join(",".join(r[:6] + ["1", "-1", "-1", "-1"]) + "\n" for r in rows)
    )
    dataset_config = {
        **trackeval.datasets.MotChallenge2DBox.get_default_dataset_config(),
        "GT_FOLDER": str(out.parent),
        "TRACKERS_FOLDER": str(tmp_path / "trackers"),
        "TRACKERS_TO_EVAL": ["self"],
        "SEQ_INFO": {out.name: None},
        "SKIP_SPLIT_FOL": True,
        "OUTPUT_FOLDER": str(tmp_path / "results"),
        "PRINT_CONFIG": False,
    }
    eval_config = {
        **trackeval.Evaluator.get_default_eval_config(),
        "USE_PARALLEL": False,
        "PRINT_RESULTS": False,
        "PRINT_CONFIG": False,
        "OUTPUT_SUMMARY": False,
        "OUTPUT_DETAILED": False,
        "PLOT_CURVES": False,
        "TIME_PROGRESS": False,
        "DISPLAY_LESS_PROGRESS": True,
    }
    metrics = [trackeval.metrics.HOTA(), trackeval.metrics.CLEAR(), trackeval.metrics.Identity()]
    with contextlib.redirect_stdout(io.StringIO()):
        results, messages = trackeval.Evaluator(eval_config).evaluate(
            [trackeval.datasets.MotChallenge2DBox(dataset_config)], metrics
        )
    scores = results["MotChallenge2DBox"]["self"]["COMBINED_SEQ"]["pedestrian"]
    assert np.mean(scores["HOTA"]["HOTA"]) == pytest.approx(1.0)
    assert scores["CLEAR"]["MOTA"] == pytest.approx(1.0) and scores["Identity"][
        "IDF1"
    ] == pytest.approx(1.0)


def test_pose_file_matches_truth(sequence):
    out, _ = sequence
    poses = json.loads((out / "poses.json").read_text())
    camera = Camera.from_dict(
        {
            k: poses["camera"][k]
            for k in ("camera_id", "width", "height", "K", "dist", "T_world_camera")
        }
    )
    record = poses["frames"][0]["objects"][0]
    T_world_robot = np.array(record["T_world_robot"])
    T_camera_robot = camera.T_camera_world @ T_world_robot
    assert np.allclose(np.array(record["cam_R_m2c"]).reshape(3, 3), T_camera_robot[:3, :3])
    assert np.allclose(np.array(record["cam_t_m2c"]), T_camera_robot[:3, 3] * 1000.0)


def test_low_frame_rate_and_seed_split(tmp_path):
    low = ExportSettings(robots=2, frames=3, fps=30, seed=1, keyframe_every=10, image_format="jpg")
    summary = export_sequence(tmp_path / "low", low)
    assert summary["fps"] == 3.0 and "frameRate=3" in (tmp_path / "low" / "seqinfo.ini").read_text()
    with pytest.raises(SeedSplitError):
        export_sequence(tmp_path / "leak", ExportSettings(frames=1, seed=10_000))
    with pytest.raises(SeedSplitError):
        export_sequence(tmp_path / "wrong", ExportSettings(frames=1, seed=5, purpose="evaluation"))


def test_a_used_folder_is_refused_and_overwrite_replaces_only_the_previous_export(tmp_path):
    out = tmp_path / "seq"
    export_sequence(out, ExportSettings(robots=2, frames=4, seed=3, write_depth=True))
    (out / "notes.txt").write_text("the lab's own file")
    (out / "img1" / "README").write_text("kept: not a numbered frame")
    shorter = ExportSettings(robots=2, frames=2, seed=4)
    with pytest.raises(ExportFolderError, match=r"seq is not empty \(.*\): .*--overwrite"):
        export_sequence(out, shorter)
    assert len(list((out / "img1").glob("*.png"))) == 4  # refused before touching anything
    export_sequence(out, shorter, overwrite=True)
    assert sorted(p.name for p in (out / "img1").iterdir()) == [
        "000001.png",
        "000002.png",
        "README",
    ]
    assert "seqLength=2" in (out / "seqinfo.ini").read_text()
    assert not (out / "depth").exists()  # the previous export's depth frames, and their folder
    assert (out / "notes.txt").read_text() == "the lab's own file"
    assert json.loads((out / "sequence.json").read_text())["seed"] == 4


def test_sim_export_into_a_used_folder_is_one_line_and_exit_2(tmp_path, capsys):
    from fleetsight.cli import main

    out = tmp_path / "seq"
    out.mkdir()
    (out / "000001.png").write_bytes(b"")
    arguments = ["sim", "export", "--frames", "1", "--robots", "1", "--out", str(out)]
    assert main(arguments) == 2
    error = capsys.readouterr().err
    assert error.startswith(f"fleetsight: error: {out} is not empty (000001.png)")
    assert "--overwrite" in error and error.count("\n") == 1
    assert main([*arguments, "--overwrite"]) == 0
    assert (out / "000001.png").exists()  # outside img1/: not a file an export writes
    assert (out / "img1" / "000001.png").exists()
