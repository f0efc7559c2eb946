"""Config profiles (`profile: accurate | fast`, `--profile`): what each sets, that the file and the
environment win over it, and that `fast` serves the same keypoints as the defaults from the
shipped weights' ONNX export, which the runner writes into the cache when it is missing."""

from __future__ import annotations

import argparse
import shutil

import numpy as np
import pytest

from fleetsight.common.errors import ConfigError
from fleetsight.common.settings import load_settings
from fleetsight.detector import onnx_cache
from fleetsight.settings import PROFILES, FleetSightSettings, apply_profile
from fleetsight.supervisor.commands import _use_profile


@pytest.fixture
def no_profile_variable(monkeypatch):
    for name in ("FLEETSIGHT_PROFILE", "FLEETSIGHT_DETECTOR__MODEL__THREADS"):
        monkeypatch.delenv(name, raising=False)
    return monkeypatch


def test_fast_serves_the_network_under_onnx_runtime_and_accurate_is_the_default(
    no_profile_variable,
):
    default = FleetSightSettings().detector.model
    accurate = FleetSightSettings(profile="accurate").detector.model
    fast = FleetSightSettings(profile="fast").detector.model
    assert (default.backend, default.threads) == ("torch", 1)
    assert accurate == default
    assert (fast.backend, fast.threads, fast.weights) == ("onnx", 2, None)
    # Only the runtime differs: the refiner, its precision and flip test and the thresholds are
    # the defaults'.
    same = {"backend", "threads"}
    assert fast.model_dump(exclude=same) == default.model_dump(exclude=same)


def test_the_file_and_the_environment_win_over_the_profile(tmp_path, no_profile_variable):
    config = tmp_path / "lab.yaml"
    config.write_text("profile: fast\ndetector:\n  model: {threads: 1}\n")
    model = load_settings(FleetSightSettings, config).detector.model
    assert (model.backend, model.threads) == ("onnx", 1)
    no_profile_variable.setenv("FLEETSIGHT_PROFILE", "accurate")  # the variable beats the file
    assert load_settings(FleetSightSettings, config).detector.model.backend == "torch"


@pytest.mark.parametrize(
    "model",
    [{"type": "colour_blob"}, {"weights": "/models/lab.pt"}, {"backend": "ultralytics_onnx"}],
)
def test_a_model_of_its_own_keeps_its_own_runtime(model):
    merged = apply_profile({"detector": {"model": model}}, "fast")
    assert merged["detector"]["model"] == model


def test_an_unknown_profile_is_refused_naming_the_key_and_the_choices(tmp_path):
    config = tmp_path / "lab.yaml"
    config.write_text("profile: quick\n")
    with pytest.raises(ConfigError, match=r"profile: Input should be 'accurate' or 'fast'"):
        load_settings(FleetSightSettings, config)
    with pytest.raises(ValueError, match="unknown profile 'quick'; the profiles are accurate"):
        apply_profile({}, "quick")
    assert set(PROFILES) == {"accurate", "fast"}


def test_the_profile_flag_reaches_the_children_through_the_environment(no_profile_variable):
    _use_profile(argparse.Namespace(profile="fast"))
    import os

    assert os.environ["FLEETSIGHT_PROFILE"] == "fast"
    assert FleetSightSettings().detector.model.backend == "onnx"


def test_the_cache_is_named_by_the_weights_contents(tmp_path, monkeypatch):
    from fleetsight.detector.refiner.onnx_refiner import ONNX_REFINER_NAME

    assert onnx_cache.REFINER_ONNX_NAME == ONNX_REFINER_NAME
    first, second = tmp_path / "a.pt", tmp_path / "b.pt"
    first.write_bytes(b"one")
    second.write_bytes(b"two")
    before = onnx_cache.shipped_fingerprint(first, second)
    second.write_bytes(b"new refiner")
    assert onnx_cache.shipped_fingerprint(first, second) != before
    monkeypatch.setenv(onnx_cache.CACHE_ENV, str(tmp_path / "cache"))
    assert onnx_cache.cached_export_dir().parent == tmp_path / "cache"


@pytest.mark.timeout(600)
def test_fast_exports_the_shipped_weights_once_and_finds_the_same_robots(
    tmp_path, monkeypatch, shipped_onnx
):
    from fleetsight.arena.scene import Arena
    from fleetsight.detector.backends.loading import detector_from_settings
    from fleetsight.detector.export_onnx import export_shipped_to_cache
    from fleetsight.runner import _export_shipped_onnx_if_needed

    monkeypatch.setenv(onnx_cache.CACHE_ENV, str(tmp_path / "cache"))
    if onnx_cache.shipped_onnx_path() is not None:
        pytest.skip("the weights folder holds an export of its own; the cache is not read")
    # The runner's export is the session's export command's: copy that instead of exporting
    # twice, then check the runner leaves a complete cache alone.
    exported = shipped_onnx()
    target = onnx_cache.cached_export_dir()
    target.mkdir(parents=True)
    for name in onnx_cache.EXPORT_FILES:
        shutil.copy(exported.parent / name, target / name)
    assert export_shipped_to_cache() == target / onnx_cache.DETECTOR_ONNX_NAME
    _export_shipped_onnx_if_needed(FleetSightSettings(profile="fast"))
    assert sorted(p.name for p in target.parent.iterdir()) == [target.name]

    arena = Arena.from_config({"seed": 3, "motion": {"robots": 4}, "camera": {"height_m": 1.5}})
    image = arena.render(0)[0]  # a training seed: nothing is chosen on it
    fast = detector_from_settings(FleetSightSettings(profile="fast").detector.model)
    assert fast.refiner is not None
    assert fast.refiner.weights_path == target / onnx_cache.REFINER_ONNX_NAME
    accurate = detector_from_settings(FleetSightSettings(profile="accurate").detector.model)
    found_fast, found_accurate = fast.detect([image])[0], accurate.detect([image])[0]
    assert len(found_fast) == len(found_accurate) >= 3
    for a, b in zip(found_fast, found_accurate, strict=True):
        assert a.class_id == b.class_id
        assert np.allclose(a.keypoints, b.keypoints, atol=0.05)
        assert np.allclose(a.box_xyxy, b.box_xyxy, atol=0.05)


def test_the_runner_writes_a_missing_export_into_the_cache(tmp_path, monkeypatch):
    import fleetsight.detector.export_onnx as export

    monkeypatch.setenv(onnx_cache.CACHE_ENV, str(tmp_path / "cache"))
    if onnx_cache.shipped_onnx_path() is not None:
        pytest.skip("the weights folder holds an export of its own; the cache is not read")
    written: list[str] = []

    def fake_export(source, target):  # the export itself is tested above and by the CLI's
        written.append(target.name)
        target.write_bytes(b"onnx")

    def fake_quantize(source, detector, target):
        written.append(target.name)
        target.write_bytes(b"onnx")
        return target

    import fleetsight.detector.train.quantize as quantize

    monkeypatch.setattr(export, "export_onnx", fake_export)
    monkeypatch.setattr(export, "export_refiner_onnx", fake_export)
    monkeypatch.setattr(quantize, "quantize_refiner", fake_quantize)
    path = export.export_shipped_to_cache()
    assert path == onnx_cache.cached_export_dir() / onnx_cache.DETECTOR_ONNX_NAME
    assert written == list(onnx_cache.EXPORT_FILES)
    assert onnx_cache.shipped_onnx_path() == path
    # Nothing half-written is left beside it, and a second call exports nothing.
    assert [p.name for p in path.parent.parent.iterdir()] == [path.parent.name]
    export.export_shipped_to_cache()
    assert len(written) == 2
    # refiner_precision int8 asks for the INT8 twin: only it is added to the complete folder.
    assert onnx_cache.shipped_onnx_path(int8=True) is None
    assert export.export_shipped_to_cache(int8=True) == path
    assert written[2:] == [onnx_cache.REFINER_INT8_ONNX_NAME]
    assert onnx_cache.shipped_onnx_path(int8=True) == path


def test_config_check_names_the_profile_and_asks_for_no_export(tmp_path):
    import subprocess
    import sys

    from support import REPO, clean_environment

    config = tmp_path / "lab.yaml"
    config.write_text("profile: fast\n")
    environment = {**clean_environment(), onnx_cache.CACHE_ENV: str(tmp_path / "empty-cache")}
    result = subprocess.run(
        [sys.executable, "-m", "fleetsight.cli", "config", "check", str(config)],
        capture_output=True,
        text=True,
        cwd=REPO,
        env=environment,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr  # the runner writes the export; none is missing
    assert f"config file {config} with FLEETSIGHT_ overrides ONNX_CACHE" not in result.stdout
    assert "is valid (profile fast)." in result.stdout
    assert "onnx backend" in result.stdout
