import pytest

from fleetsight.common.errors import ConfigError
from fleetsight.common.settings import load_settings
from fleetsight.settings import FleetSightSettings


@pytest.fixture(autouse=True)
def clean_environment(monkeypatch):
    import os

    for name in list(os.environ):
        if name.startswith("FLEETSIGHT_"):
            monkeypatch.delenv(name)


def test_defaults_are_the_demo():
    settings = load_settings(FleetSightSettings)
    assert [c.id for c in settings.cameras] == ["cam0"]
    assert settings.zenoh.connect == ["tcp/127.0.0.1:7447"]
    assert settings.zenoh.multicast_scouting is False
    assert settings.gateway.port == 8000


def test_yaml_and_toml_files(tmp_path):
    (tmp_path / "a.yaml").write_text(
        "gateway:\n  port: 9100\ncameras:\n  - id: left\n  - id: right\n"
    )
    (tmp_path / "a.toml").write_text("[gateway]\nport = 9200\n")
    from_yaml = load_settings(FleetSightSettings, tmp_path / "a.yaml")
    assert from_yaml.gateway.port == 9100 and [c.id for c in from_yaml.cameras] == ["left", "right"]
    assert load_settings(FleetSightSettings, tmp_path / "a.toml").gateway.port == 9200


def test_unknown_key_is_named(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("tracker:\n  algorithm:\n    gate_metres: 0.3\n")
    # The key as a user writes it: no member tag of the algorithm choice inside it.
    with pytest.raises(ConfigError, match=r"\n  tracker\.algorithm\.gate_metres: unknown key$"):
        load_settings(FleetSightSettings, path)
    path.write_text(
        "tracker:\n  algorithm:\n    type: nearest_neighbour\n    max_iou_distance: 1\n"
    )
    with pytest.raises(
        ConfigError, match=r"\n  tracker\.algorithm\.max_iou_distance: unknown key$"
    ):
        load_settings(FleetSightSettings, path)


def test_wrong_value_says_what_and_where(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("gateway:\n  port: seventy\n")
    with pytest.raises(ConfigError, match=r"gateway\.port: .*integer.*seventy"):
        load_settings(FleetSightSettings, path)


def test_environment_overrides_the_file(tmp_path, monkeypatch):
    path = tmp_path / "a.yaml"
    path.write_text("gateway:\n  port: 9100\n  host: 0.0.0.0\n")
    monkeypatch.setenv("FLEETSIGHT_GATEWAY__PORT", "9300")
    monkeypatch.setenv("FLEETSIGHT_ZENOH__CONNECT", '["tcp/127.0.0.1:9999"]')
    settings = load_settings(FleetSightSettings, path)
    assert settings.gateway.port == 9300 and settings.gateway.host == "0.0.0.0"
    assert settings.zenoh.connect == ["tcp/127.0.0.1:9999"]


def test_unknown_environment_variables_are_errors(monkeypatch):
    monkeypatch.setenv("FLEETSIGHT_GATEWAY__PROT", "1")
    with pytest.raises(ConfigError, match=r"gateway\.prot: unknown key"):
        load_settings(FleetSightSettings)
    monkeypatch.delenv("FLEETSIGHT_GATEWAY__PROT")
    monkeypatch.setenv("FLEETSIGHT_GATWAY__PORT", "1")
    with pytest.raises(ConfigError, match="FLEETSIGHT_GATWAY__PORT"):
        load_settings(FleetSightSettings)


@pytest.mark.parametrize(
    "name, text, message",
    [
        ("broken.yaml", "gateway: [unclosed\n", "not valid YAML"),
        ("broken.toml", "[gateway\n", "not valid TOML"),
        ("list.yaml", "- 1\n- 2\n", "mapping at the top level"),
        ("config.ini", "[x]\n", "must end in"),
    ],
)
def test_unreadable_files(tmp_path, name, text, message):
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(ConfigError, match=message):
        load_settings(FleetSightSettings, path)


def test_missing_file():
    with pytest.raises(ConfigError, match="cannot read config file"):
        load_settings(FleetSightSettings, "/nonexistent/fleetsight.yaml")


def test_duplicate_camera_ids(tmp_path):
    path = tmp_path / "a.yaml"
    path.write_text("cameras:\n  - id: a\n  - id: a\n")
    with pytest.raises(ConfigError, match="repeated: a"):
        load_settings(FleetSightSettings, path)


def test_nan_is_refused(tmp_path):
    path = tmp_path / "a.yaml"
    path.write_text("tracker:\n  algorithm:\n    type: nearest_neighbour\n    gate_m: .nan\n")
    with pytest.raises(ConfigError, match="gate_m"):
        load_settings(FleetSightSettings, path)


def test_a_choice_without_type_tunes_the_default(tmp_path):
    path = tmp_path / "a.yaml"
    path.write_text("tracker:\n  algorithm:\n    n_init: 4\n")
    assert load_settings(FleetSightSettings, path).tracker.algorithm.n_init == 4
    path.write_text("tracker:\n  algorithm:\n    type: kalman\n")
    with pytest.raises(ConfigError) as refused:
        load_settings(FleetSightSettings, path)
    assert str(refused.value).splitlines()[1:] == [
        "  tracker.algorithm.type: unknown type 'kalman'; the types are deepsort, "
        "nearest_neighbour, glomot, auto"
    ]


@pytest.mark.parametrize(
    "yaml_text, key, types",
    [
        ("cameras:\n  - source: {type: webcam}\n", "cameras.0.source.type", "synthetic, sim,"),
        ("detector:\n  model: {type: yolo}\n", "detector.model.type", "network, colour_blob"),
        ("pose:\n  solver: {type: epnp}\n", "pose.solver.type", "planar, pnp_ft"),
    ],
)
def test_every_choice_names_its_types(tmp_path, yaml_text, key, types):
    path = tmp_path / "a.yaml"
    path.write_text(yaml_text)
    with pytest.raises(ConfigError) as refused:
        load_settings(FleetSightSettings, path)
    message = str(refused.value)
    assert f"{key}: unknown type" in message and f"the types are {types}" in message
    assert "tag" not in message  # pydantic's discriminator wording stays inside


def test_a_list_variable_must_be_json(monkeypatch):
    monkeypatch.setenv("FLEETSIGHT_ZENOH__CONNECT", "tcp/10.0.0.2:7447")
    with pytest.raises(ConfigError) as refused:
        load_settings(FleetSightSettings)
    assert str(refused.value) == (
        "environment variable FLEETSIGHT_ZENOH__CONNECT (zenoh.connect) takes JSON (a list, e.g. "
        """FLEETSIGHT_ZENOH__CONNECT='["tcp/127.0.0.1:7447"]'); got 'tcp/10.0.0.2:7447'"""
    )
    monkeypatch.delenv("FLEETSIGHT_ZENOH__CONNECT")
    monkeypatch.setenv("FLEETSIGHT_ROUTER", "on")
    with pytest.raises(ConfigError, match=r"FLEETSIGHT_ROUTER \(router\) takes JSON \(a mapping\)"):
        load_settings(FleetSightSettings)


def test_scalar_variables_need_no_json(monkeypatch):
    monkeypatch.setenv("FLEETSIGHT_ZENOH__MODE", "peer")
    monkeypatch.setenv("FLEETSIGHT_GATEWAY__HOST", "0.0.0.0")
    settings = load_settings(FleetSightSettings)
    assert settings.zenoh.mode == "peer" and settings.gateway.host == "0.0.0.0"


def test_detector_backend_options_must_fit(tmp_path):
    path = tmp_path / "a.yaml"
    path.write_text(
        "detector:\n  model:\n    type: network\n    backend: onnx\n    model_map: map.json\n"
    )
    with pytest.raises(ConfigError, match="model_map is for backend ultralytics_onnx only"):
        load_settings(FleetSightSettings, path)
    path.write_text("detector:\n  model:\n    type: network\n    backend: onnx\n    device: cuda\n")
    with pytest.raises(ConfigError, match="runs on the CPU only"):
        load_settings(FleetSightSettings, path)
