"""GLoMOT's parts: pseudo-depth by hand, pruning, ACAM, the one-to-one assignment, the weight
file's checks, the numpy forward against its torch twin, and a short training run."""

from pathlib import Path

import numpy as np
import pytest

from fleetsight.tracker.glomot.buffer import GlomotTrack, NodeBufferPool, damped_velocity
from fleetsight.tracker.glomot.features import (
    FEATURES,
    DetectionNodes,
    SourceNodes,
    edge_features,
    prune,
    pseudo_depth,
)
from fleetsight.tracker.glomot.network import (
    GlomotWeightsError,
    NumpyOps,
    acam_weights,
    load_weights,
    random_model,
    save_weights,
)
from fleetsight.tracker.glomot.tracker import assign


def test_pseudo_depth_of_a_hand_case():
    # Image 100 px high. A: 10x20 at (20, 50), foot at 60. B: 20x40 at (30, 60), foot at 80,
    # overlapping A on x 20..25 (A spans 15..25, B 20..40) and y 40..60 (A 40..60, B 40..80):
    # 5 x 20 = 100 px^2, a half of A's 200 and an eighth of B's 800.
    boxes = np.array([[20, 50, 10, 20], [30, 60, 20, 40]], dtype=float)
    depth = pseudo_depth(boxes, 100.0)
    size = np.array([0.0, 600 / (600 + 1e-6)])
    position = np.array([1 - 60 / 100, 1 - 80 / 100])
    occlusion = np.array([1 / (1 + 100 / 200), 1 / (1 + 100 / 800)])
    np.testing.assert_allclose(depth, 0.4 * size + 0.2 * position + 0.4 * occlusion, rtol=1e-6)
    np.testing.assert_allclose(depth, [0.08 + 0.4 / 1.5, 0.4 + 0.04 + 0.4 / 1.125], rtol=1e-5)


def test_a_lone_box_has_no_size_depth_and_no_occlusion():
    depth = pseudo_depth(np.array([[50, 50, 10, 20]], dtype=float), 100.0)
    np.testing.assert_allclose(depth, [0.2 * (1 - 0.6) + 0.4 * 1.0])


def _sources(boxes, velocity=None, dt=1.0):
    boxes = np.array(boxes, dtype=float)
    n = len(boxes)
    return SourceNodes(
        box=boxes,
        velocity=np.zeros((n, 2)) if velocity is None else np.array(velocity, dtype=float),
        has_velocity=np.full(n, velocity is not None),
        dt_s=np.full(n, dt),
        depth=np.zeros(n),
        embedding=None,
        has_embedding=np.zeros(n, dtype=bool),
        std=np.zeros(n),
    )


def _detections(boxes):
    boxes = np.array(boxes, dtype=float)
    return DetectionNodes(boxes, np.zeros(len(boxes)), None, np.zeros(len(boxes), dtype=bool))


def test_pruning_by_distance_follows_the_prediction_and_knn_is_mutual():
    sources = _sources([[0, 0, 10, 100], [1000, 0, 10, 100]], velocity=[[200, 0], [0, 0]])
    detections = _detections([[200, 0, 10, 100], [1000, 50, 10, 100], [600, 0, 10, 100]])
    kept = prune(sources, detections, "distance", 1.0, 0.0, 1)
    assert kept.tolist() == [[True, False, False], [False, True, False]]
    mutual = prune(sources, detections, "knn", 1.0, 0.0, 1)
    assert mutual.tolist() == [[True, False, False], [False, True, False]]
    either = prune(sources, detections, "either", 1.0, 0.0, 2)
    assert either[0, 2] and not prune(sources, detections, "both", 1.0, 0.0, 2)[0, 2]


def test_edge_features_have_the_issues_layout_and_work_without_appearance():
    sources = _sources([[100, 100, 20, 50]], velocity=[[10, 0]], dt=0.5)
    detections = _detections([[110, 110, 22, 55]])
    x, context = edge_features(sources, detections, np.array([0]), np.array([0]))
    row = dict(zip(FEATURES, x[0].tolist(), strict=True))
    assert row["app_present"] == 0 and row["app_cos_distance"] == 0
    # Foot points (100, 125) -> (110, 137.5): dx 10 / 50, dy 12.5 / 50.
    assert row["pos_foot_dx"] == pytest.approx(0.2) and row["pos_foot_dy"] == pytest.approx(0.25)
    assert row["pos_log_h_ratio"] == pytest.approx(np.log(1.1))
    assert row["pos_dt_s"] == pytest.approx(0.5)
    # Predicted foot (105, 125): the motion residual is (5, 12.5) / 50.
    assert row["mo_dx"] == pytest.approx(0.1) and row["mo_dy"] == pytest.approx(0.25)
    assert row["mo_has_velocity"] == 1
    assert context.shape == (1, 3)


def test_acam_weights_sum_to_one_and_react_to_context():
    model = random_model(seed=3)
    contexts = np.array(
        [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.1, 0.9, 1.0], [0.9, 0.05, 1.0]], dtype=np.float32
    )
    weights = acam_weights(model.params, contexts, NumpyOps(), model.arch.temperature)
    np.testing.assert_allclose(weights.sum(axis=1), 1.0, rtol=1e-6)
    assert np.ptp(weights[:, 0]) > 1e-3  # other contexts, other weights


def test_assignment_is_one_to_one_and_respects_the_threshold():
    scores = np.array([[0.9, 0.8, 0.1], [0.85, 0.2, 0.0], [0.1, 0.1, 0.05]])
    matches = assign(scores, 0.3)
    assert sorted(matches) == [(0, 1), (1, 0)]  # 0.8 + 0.85 beats 0.9 + 0.2
    assert len({i for i, _ in matches}) == len({j for _, j in matches}) == len(matches)
    assert assign(np.zeros((2, 0)), 0.3) == [] and assign(scores, 0.95) == []


def test_the_pool_expires_nodes_past_max_age_and_releases_matched_ones():
    pool = NodeBufferPool(max_age_s=1.0)
    old = GlomotTrack(1, 0, "person", np.array([0, 0, 1, 2.0]), time_s=0.0, depth=0.0)
    young = GlomotTrack(2, 0, "person", np.array([0, 0, 1, 2.0]), time_s=0.8, depth=0.0)
    pool.cache(old), pool.cache(young)
    assert pool.expire(1.5) == [old] and pool.holds(young) and not pool.holds(old)
    pool.release(young)
    assert len(pool) == 0


def test_damped_velocity_covers_less_than_the_straight_line():
    velocity = damped_velocity(np.array([[1.0, 0.0]]), np.array([2.0]), tau_s=2.0)
    assert velocity[0, 0] == pytest.approx(1 - np.exp(-1))


def test_weights_round_trip_and_bad_files_are_refused_with_the_reason(tmp_path):
    model = random_model(seed=1)
    path = tmp_path / "w.npz"
    save_weights(path, model.params, model.arch, {"trained": False})
    loaded = load_weights(path)
    assert all(np.array_equal(loaded.params[k], v) for k, v in model.params.items())
    assert model.size_bytes <= 1.11e6
    other = tmp_path / "other.npz"
    save_weights(other, model.params, model.arch, {})
    data = dict(np.load(other))
    import json

    meta = json.loads(str(data.pop("__metadata__")))
    meta["features"] = meta["features"][:-1]
    np.savez(other, __metadata__=np.array(json.dumps(meta)), **data)
    with pytest.raises(GlomotWeightsError, match="trained on the features"):
        load_weights(other)
    params = dict(model.params)
    params["classify2.weight"] = np.zeros((1, 3), np.float32)
    save_weights(other, params, model.arch, {})
    with pytest.raises(GlomotWeightsError, match="shape"):
        load_weights(other)
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(GlomotWeightsError, match="cannot read"):
        load_weights(tmp_path / "junk.npz")
    with pytest.raises(GlomotWeightsError, match="cannot read"):
        load_weights(tmp_path / "missing.npz")


def _write_walkers(root: Path, frames: int = 80, walkers: int = 6) -> Path:
    """A MOT17-style sequence of walkers crossing a 640x480 image, detections = gt jittered."""
    rng = np.random.default_rng(0)
    folder = root / "WALK-01"
    (folder / "gt").mkdir(parents=True)
    (folder / "det").mkdir()
    (folder / "seqinfo.ini").write_text(
        f"[Sequence]\nname=WALK-01\nframeRate=10\nseqLength={frames}\nimWidth=640\nimHeight=480\n"
    )
    start = rng.uniform([50, 150], [590, 400], (walkers, 2))
    velocity = rng.normal(0, 6, (walkers, 2))
    gt, det = [], []
    for f in range(1, frames + 1):
        for k in range(walkers):
            x, y = start[k] + velocity[k] * f
            gt.append([f, k + 1, x - 20, y - 50, 40, 100, 1, 1, 1.0])
            if rng.uniform() > 0.1:
                jx, jy = rng.normal(0, 2, 2)
                det.append([f, -1, x - 20 + jx, y - 50 + jy, 40, 100, 0.9, -1, -1, -1])
    np.savetxt(folder / "gt" / "gt.txt", np.array(gt), fmt="%.3f", delimiter=",")
    np.savetxt(folder / "det" / "det_noise.txt", np.array(det), fmt="%.3f", delimiter=",")
    return folder


def test_numpy_inference_matches_the_torch_model_and_a_short_run_lowers_the_loss(tmp_path):
    torch = pytest.importorskip("torch")
    from fleetsight.tracker.glomot.network import EdgeGraph, forward
    from fleetsight.tracker.glomot.train.loop import GlomotTrainConfig, GlomotTrainer

    _write_walkers(tmp_path / "MOT17-tiny")
    config = GlomotTrainConfig(
        data=tmp_path / "MOT17-tiny",
        out=tmp_path / "w.npz",
        steps=40,
        batch=4,
        learning_rate=3e-3,
        checkpoint_every=20,
        checkpoint_dir=tmp_path / "ck",
        progress=False,
    )
    trainer = GlomotTrainer(config)
    fixed = trainer.sample_batch()
    with torch.no_grad():
        before = float(trainer.batch_losses(fixed)["total"])
    trainer.run()
    with torch.no_grad():
        after = float(trainer.batch_losses(fixed)["total"])
        logits, _ = trainer.model(fixed.edges)
    assert after < 0.8 * before
    exported = load_weights(config.out)
    assert exported.metadata["steps"] == 40
    e = fixed.edges
    graph = EdgeGraph(
        e.x.numpy(),
        e.context.numpy(),
        e.dt_s.numpy(),
        e.source.numpy(),
        e.detection.numpy(),
        e.sources,
        e.detections,
    )
    numpy_logits, _ = forward(exported.params, graph, NumpyOps(), exported.arch)
    np.testing.assert_allclose(numpy_logits, logits.numpy(), atol=1e-4)
    # Resume continues from the last checkpoint's step.
    resumed = GlomotTrainer(GlomotTrainConfig(**{**config.__dict__, "steps": 45, "resume": True}))
    resumed.run()
    assert resumed.step == 45


def test_training_refuses_evaluation_data(tmp_path):
    pytest.importorskip("torch")
    from fleetsight.common.errors import ConfigError
    from fleetsight.tracker.glomot.train.loop import GlomotTrainConfig, GlomotTrainer

    with pytest.raises(ConfigError, match="training halves only"):
        GlomotTrainer(GlomotTrainConfig(data=tmp_path / "MOT15-train"))


def test_the_camera_shift_is_the_median_offset_to_the_nearest_detections():
    from fleetsight.tracker.glomot.features import camera_shift

    predicted = np.array([[100, 100, 20, 100], [300, 100, 20, 100], [500, 100, 20, 100.0]])
    detections = predicted + [[10, -5, 0, 0], [12, -5, 0, 0], [30, -5, 0, 0]]
    np.testing.assert_allclose(camera_shift(predicted, detections), [12, -5])
    assert camera_shift(predicted[:2], detections[:2]) is None  # too few pairs
