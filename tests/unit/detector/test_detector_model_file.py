"""The weights file: round trip, and clear refusals of missing, corrupt and mismatched files."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from fleetsight.common.errors import ModelError
from fleetsight.detector.model_file import load_model_file, save_model_file
from fleetsight.detector.model_metadata import metadata_for_registry
from fleetsight.detector.network.model import KeypointNet
from fleetsight.detector.network.spec import NetworkSpec
from fleetsight.robots.registry import load_registry

REGISTRY = load_registry()
SPEC = NetworkSpec(num_classes=len(REGISTRY), num_keypoints=22, width=0.25)


@pytest.fixture(scope="module")
def saved(tmp_path_factory) -> tuple[Path, KeypointNet]:
    torch.manual_seed(0)
    network = KeypointNet(SPEC).eval()
    path = tmp_path_factory.mktemp("weights") / "net.pt"
    save_model_file(path, network, metadata_for_registry(REGISTRY, 64, 96, SPEC))
    return path, network


def test_round_trip_keeps_metadata_and_outputs(saved):
    path, network = saved
    loaded, metadata = load_model_file(path, REGISTRY)
    assert metadata.class_names == REGISTRY.class_names
    assert metadata.keypoint_names[1] == REGISTRY.robot_types[1].keypoint_names
    assert (metadata.input_height, metadata.input_width, metadata.network) == (64, 96, SPEC)
    images = torch.rand(1, 3, 64, 96)
    with torch.inference_mode():
        # fp16 storage: outputs agree to fp16 precision of the weights.
        assert torch.allclose(loaded(images), network(images), atol=0.05)


def test_missing_file_is_named(tmp_path):
    with pytest.raises(ModelError, match=r"nothere\.pt: file not found"):
        load_model_file(tmp_path / "nothere.pt", REGISTRY)


@pytest.mark.parametrize("damage", ["truncate", "garbage", "empty"])
def test_corrupt_file_is_refused_with_its_name(saved, tmp_path, damage):
    data = saved[0].read_bytes()
    broken = tmp_path / f"{damage}.pt"
    broken.write_bytes(
        {"truncate": data[: len(data) // 2], "garbage": b"\x00not a model" * 100, "empty": b""}[
            damage
        ]
    )
    with pytest.raises(
        ModelError, match=rf"{damage}\.pt: not a FleetSight detector weights file, or corrupt"
    ):
        load_model_file(broken, REGISTRY)


def test_other_archive_format_is_refused(tmp_path):
    path = tmp_path / "other.pt"
    torch.save({"format": "someone.else", "state_dict": {}}, path)
    with pytest.raises(ModelError, match=r"other\.pt: format 'someone.else'"):
        load_model_file(path, REGISTRY)


def _rewrite(saved_path: Path, tmp_path: Path, name: str, edit) -> Path:
    archive = torch.load(saved_path, weights_only=True)
    edit(archive)
    path = tmp_path / name
    torch.save(archive, path)
    return path


def test_class_names_differing_from_the_registry_are_refused(saved, tmp_path):
    def rename(archive):
        archive["metadata"]["class_names"] = ["a", "b", "c"]

    with pytest.raises(
        ModelError, match=r"classes.pt: trained for robot classes \['a', 'b', 'c'\]"
    ):
        load_model_file(_rewrite(saved[0], tmp_path, "classes.pt", rename), REGISTRY)


def test_keypoint_names_differing_from_the_registry_are_refused(saved, tmp_path):
    def rename(archive):
        archive["metadata"]["keypoint_names"][2][5] = "elsewhere"

    with pytest.raises(ModelError, match=r"keypoint names of 'omni_3wheel' differ .* index 5"):
        load_model_file(_rewrite(saved[0], tmp_path, "keypoints.pt", rename), REGISTRY)


def test_tensors_not_fitting_the_spec_are_refused(saved, tmp_path):
    def widen(archive):
        archive["metadata"]["network"]["width"] = 0.5

    with pytest.raises(ModelError, match=r"spec.pt: tensors do not match the network spec"):
        load_model_file(_rewrite(saved[0], tmp_path, "spec.pt", widen), REGISTRY)


def test_newer_format_version_is_refused(saved, tmp_path):
    def bump(archive):
        archive["metadata"]["format_version"] = 99

    with pytest.raises(ModelError, match=r"version.pt: format version 99"):
        load_model_file(_rewrite(saved[0], tmp_path, "version.pt", bump), REGISTRY)


def test_invalid_metadata_is_refused(saved, tmp_path):
    def drop(archive):
        del archive["metadata"]["input_height"]

    with pytest.raises(ModelError, match=r"meta.pt: invalid metadata"):
        load_model_file(_rewrite(saved[0], tmp_path, "meta.pt", drop), REGISTRY)
