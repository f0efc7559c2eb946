"""GLoMOT's ablation variants (the paper's Tables 2 and 3): what each switches, the plain edge
classifier against its torch twin, training graphs built with a variant's settings, and
`eval tracking --ablation` writing one entry per variant."""

import itertools
import json
from pathlib import Path

import numpy as np
import pytest

from fleetsight.cli import main
from fleetsight.common.errors import ConfigError
from fleetsight.tracker.glomot.ablation import VARIANTS, variant, variants_in
from fleetsight.tracker.glomot.network import (
    NumpyOps,
    forward,
    load_weights,
    random_model,
    save_weights,
)


def _write_walkers(root: Path, frames: int = 60, walkers: int = 5) -> Path:
    """A MOT17-style sequence of walkers crossing a 640x480 image, detections = gt jittered."""
    rng = np.random.default_rng(1)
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
            jx, jy = rng.normal(0, 2, 2)
            det.append([f, -1, x - 20 + jx, y - 50 + jy, 40, 100, 0.9, -1, -1, -1])
    np.savetxt(folder / "gt" / "gt.txt", np.array(gt), fmt="%.3f", delimiter=",")
    np.savetxt(folder / "det" / "det_noise.txt", np.array(det), fmt="%.3f", delimiter=",")
    return root


def test_the_variants_are_table_2s_eight_combinations_and_table_3s_depth_parts():
    switches = {(v.motion_update, v.message_passing, v.uses_depth) for v in VARIANTS}
    assert switches == set(itertools.product([True, False], repeat=3))
    parts = {v.pseudo_depth for v in VARIANTS if v.motion_update and v.message_passing}
    assert parts == {(0.4, 0.2, 0.4), (0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)}
    assert len({v.name for v in VARIANTS}) == len(VARIANTS)
    settings = variant("no-nm").settings()
    assert not settings.motion_update and settings.pseudo_depth == (0.4, 0.2, 0.4)
    with pytest.raises(ConfigError, match="unknown GLoMOT variant 'nope'"):
        variant("nope")


def test_the_plain_edge_classifier_is_small_and_reads_only_its_own_edge():
    plain = random_model(0, variant("no-smp").architecture())
    full = random_model(0)
    assert plain.size_bytes < full.size_bytes / 3
    assert not any(name.startswith(("acam", "tam", "update")) for name in plain.params)
    graph = _two_edge_graph()
    logits, weights = forward(plain.params, graph, NumpyOps(), plain.arch)
    np.testing.assert_allclose(weights, 0.5)
    # A plain classifier scores an edge from its features alone: adding a neighbour edge to
    # the same detection leaves the first edge's logit as it was; message passing changes it.
    alone = _two_edge_graph(edges=1)
    first, _ = forward(plain.params, alone, NumpyOps(), plain.arch)
    np.testing.assert_allclose(first[0], logits[0], rtol=1e-6)
    passed, _ = forward(full.params, graph, NumpyOps(), full.arch)
    passed_alone, _ = forward(full.params, alone, NumpyOps(), full.arch)
    assert abs(float(passed[0] - passed_alone[0])) > 1e-6


def _two_edge_graph(edges: int = 2):
    from fleetsight.tracker.glomot.network import EdgeGraph

    rng = np.random.default_rng(3)
    x = rng.normal(size=(edges, 13)).astype(np.float32)
    return EdgeGraph(
        x=x,
        context=np.abs(rng.normal(size=(edges, 3))).astype(np.float32),
        dt_s=np.full((edges, 1), 0.1, np.float32),
        source=np.arange(edges),
        detection=np.zeros(edges, dtype=int),
        sources=edges,
        detections=1,
    )


def test_a_variant_trains_on_graphs_built_with_its_settings(tmp_path):
    torch = pytest.importorskip("torch")
    from fleetsight.tracker.glomot.network import EdgeGraph
    from fleetsight.tracker.glomot.train.loop import GlomotTrainConfig, GlomotTrainer

    data = _write_walkers(tmp_path / "MOT17-tiny")
    config = GlomotTrainConfig(
        data=data,
        out=tmp_path / "plain.npz",
        steps=10,
        batch=4,
        checkpoint_every=10,
        checkpoint_dir=tmp_path / "ck",
        progress=False,
        variant="pd-only",  # no NM, no SMP, the fused pseudo-depth
    )
    trainer = GlomotTrainer(config)
    batch = trainer.sample_batch()
    x = batch.edges.x.numpy()
    assert not x[:, 10].any()  # no NM: no source is advanced, none "has a velocity"
    np.testing.assert_allclose(x[:, 7:9], x[:, 2:4], atol=1e-6)  # residual = plain displacement
    assert x[:, 12].any()  # the pseudo-depth is fed
    trainer.run()
    exported = load_weights(config.out)
    assert exported.metadata["variant"] == "pd-only" and not exported.metadata["NM"]
    assert not exported.arch.message_passing
    e = batch.edges
    graph = EdgeGraph(
        e.x.numpy(),
        e.context.numpy(),
        e.dt_s.numpy(),
        e.source.numpy(),
        e.detection.numpy(),
        e.sources,
        e.detections,
    )
    with torch.no_grad():
        logits, _ = trainer.model(batch.edges)
    numpy_logits, _ = forward(exported.params, graph, NumpyOps(), exported.arch)
    np.testing.assert_allclose(numpy_logits, logits.numpy(), atol=1e-4)
    no_depth = GlomotTrainer(GlomotTrainConfig(**{**config.__dict__, "variant": "no-pd"}))
    assert not no_depth.sample_batch().edges.x[:, 11:13].numpy().any()


def _variant_file(folder: Path, name: str, seed: int = 0) -> None:
    item = variant(name)
    model = random_model(seed, item.architecture())
    save_weights(item.weights_in(folder), model.params, model.arch, item.describe())


def test_eval_ablation_writes_one_entry_per_variant_in_the_trackers_layout(tmp_path, capsys):
    data = _write_walkers(tmp_path / "data")
    folder = tmp_path / "variants"
    for name in ("full", "no-smp"):
        _variant_file(folder, name)
    out = tmp_path / "ablation.json"
    arguments = ["--data", str(data), "--gaps", "1,5", "--tracker", "glomot", "--json", str(out)]
    assert main(["eval", "tracking", *arguments, "--ablation", str(folder)]) == 0
    documents = json.loads(out.read_text())
    assert [d["variant"] for d in documents] == ["full", "no-smp"]
    for document in documents:
        assert document["tracker"] == "glomot" and set(document["gaps"]) == {"1", "5"}
        assert {"HOTA", "IDF1", "DetA", "AssA", "MOTA", "IDSW"} <= set(document["gaps"]["5"])
    assert documents[1]["SMP"] is False and documents[1]["NM"] is True
    printed = capsys.readouterr().out
    assert "| variant | NM | SMP |" in printed and "| no-smp | ✓ |  |" in printed


def test_ablation_refuses_a_wrong_folder_a_mislabelled_file_and_other_trackers(tmp_path, capsys):
    data = _write_walkers(tmp_path / "data")
    with pytest.raises(ConfigError, match="no variant weights"):
        variants_in(tmp_path)
    folder = tmp_path / "variants"
    folder.mkdir()
    model = random_model(0)
    save_weights(variant("no-pd").weights_in(folder), model.params, model.arch, {"variant": "full"})
    base = ["eval", "tracking", "--data", str(data), "--gaps", "1"]
    assert main([*base, "--tracker", "glomot", "--ablation", str(folder)]) == 2
    assert "trained as variant 'full', not 'no-pd'" in capsys.readouterr().err
    assert main([*base, "--ablation", str(folder)]) == 2
    assert "--tracker glomot" in capsys.readouterr().err


def _noise(miss: float = 0.0, ghosts: float = 0.0):
    from fleetsight.tracker.glomot.train.arena_data import NoiseModel

    return NoiseModel(
        seed=1,
        frames=10,
        scenario="default",
        miss_rate=[miss, miss, miss],
        robots=[0, 0, 10],
        errors_m=[[0.002, -0.001], [-0.001, 0.0]],
        std_m=[0.003],
        false_positives_per_frame=ghosts,
        false_positive_offsets_m=[[0.05, 0.0]],
    )


def test_arena_training_sequences_are_floor_poses_with_the_measured_noise(tmp_path):
    from fleetsight.arena.seeds import SeedSplitError
    from fleetsight.tracker.glomot.settings import GlomotSettings
    from fleetsight.tracker.glomot.train.arena_data import NoiseModel, arena_training_sequence
    from fleetsight.tracker.glomot.train.data import sample_graph

    settings = GlomotSettings()
    with pytest.raises(SeedSplitError, match="reserved for evaluation"):
        arena_training_sequence(10100, 5, _noise(), settings)
    clean = arena_training_sequence(3, 30, _noise(), settings)
    assert clean.world and len(clean.frames) == 30
    first = clean.frames[0]
    assert len(first.box) == 5 and set(first.identity) == {1, 2, 3, 4, 5}
    np.testing.assert_allclose(first.box[:, 2:], settings.world.object_size_m)
    assert not first.depth.any() and np.allclose(first.std, 0.003 / settings.world.object_size_m)
    missed = arena_training_sequence(3, 30, _noise(miss=1.0), settings)
    assert all(len(f.box) == 0 for f in missed.frames)
    ghosts = arena_training_sequence(3, 30, _noise(ghosts=2.0), settings)
    assert sum(int((f.identity == -1).sum()) for f in ghosts.frames) > 20
    rng = np.random.default_rng(0)
    graphs = [sample_graph(clean, rng, settings) for _ in range(20)]
    graphs = [g for g in graphs if g is not None]
    assert graphs and all(g.label.any() for g in graphs)
    assert all(not g.edges.x[:, 4:6].any() for g in graphs)  # no size ratios on the floor
    path = tmp_path / "noise.json"
    _noise().save(path)
    assert NoiseModel.load(path) == _noise()


def test_training_with_arena_seeds_refuses_evaluation_seeds_before_any_work(tmp_path):
    pytest.importorskip("torch")
    from fleetsight.arena.seeds import SeedSplitError
    from fleetsight.tracker.glomot.train.loop import GlomotTrainConfig, GlomotTrainer

    data = _write_walkers(tmp_path / "MOT17-tiny")
    noise = tmp_path / "noise.json"
    _noise().save(noise)
    with pytest.raises(SeedSplitError):
        GlomotTrainer(GlomotTrainConfig(data=data, arena_seeds=(2, 10000), arena_noise=noise))
    config = GlomotTrainConfig(
        data=data,
        out=tmp_path / "w.npz",
        steps=4,
        batch=8,
        checkpoint_every=10,
        checkpoint_dir=tmp_path / "ck",
        progress=False,
        arena_seeds=(2,),
        arena_frames=40,
        arena_noise=noise,
        arena_share=0.5,
    )
    trainer = GlomotTrainer(config)
    assert [s.name for s in trainer.sequences] == ["WALK-01", "arena-default-2"]
    np.testing.assert_allclose(trainer.weights, [0.5, 0.5])
    trainer.run()
    arena = load_weights(config.out).metadata["arena"]
    assert arena["seeds"] == [2] and arena["noise"]["seed"] == 1


def test_the_shipped_variants_are_all_there_and_each_is_its_variants():
    from fleetsight.tracker.evaluation.ablation import _check_variant_file
    from fleetsight.tracker.glomot.ablation import ABLATION_WEIGHTS

    shipped = variants_in(ABLATION_WEIGHTS)
    assert [v.name for v in shipped] == [v.name for v in VARIANTS]
    for item in shipped:
        _check_variant_file(item, ABLATION_WEIGHTS)
        metadata = load_weights(item.weights_in(ABLATION_WEIGHTS)).metadata
        assert (
            metadata["steps"] == 1000
            and metadata["settings"]["motion_update"] is item.motion_update
        )
        assert tuple(metadata["settings"]["pseudo_depth"]) == item.pseudo_depth
