"""`supervisor.detectors`: several detector children from one config, each taking its own cameras;
the mistakes (a camera taken twice, an unknown one, a list `up` would not run) refused with the
reason, a camera no detector takes warned of; health expects each instance."""

import argparse

import pytest
from pydantic import ValidationError

from fleetsight.gateway.health import HealthSources
from fleetsight.settings import FleetSightSettings
from fleetsight.supervisor.commands import _with_instance_cameras
from fleetsight.supervisor.config_check import idle_cameras_note, summary
from fleetsight.supervisor.supervisor import child_specs

CAMERAS = [{"id": "cam0"}, {"id": "cam1"}, {"id": "cam2"}]


def settings(detectors, services=None) -> FleetSightSettings:
    supervisor = {"detectors": detectors}
    if services is not None:
        supervisor["services"] = services
    return FleetSightSettings(cameras=CAMERAS, supervisor=supervisor)


SPLIT = [
    {"instance": "det-a", "cameras": ["cam0"]},
    {"instance": "det-b", "cameras": ["cam1", "cam2"]},
]


def test_each_detector_instance_is_its_own_child():
    specs = child_specs(settings(SPLIT), "x.yaml")
    names = [spec.name for spec in specs]
    assert names == [
        "router",
        *("camera-cam0", "camera-cam1", "camera-cam2"),
        *("detector-det-a", "detector-det-b"),
        *("pose", "tracker", "gateway"),
    ]
    det_a = specs[4]
    assert det_a.service == "detector" and det_a.instance == "det-a"
    assert det_a.argv[-5:] == ["detector", "--instance", "det-a", "--config", "x.yaml"]


def test_without_the_list_one_detector_runs_as_before():
    default = FleetSightSettings(cameras=CAMERAS)
    (detector,) = [spec for spec in child_specs(default, None) if spec.service == "detector"]
    assert detector.name == "detector" and detector.instance == "detector"
    assert idle_cameras_note(default) is None and default.cameras_without_a_detector() == []


def test_a_named_instance_takes_its_entrys_cameras():
    config = settings(SPLIT)
    assert _with_instance_cameras(config, "det-b").detector.cameras == ["cam1", "cam2"]
    assert _with_instance_cameras(config, "det-a").detector.cameras == ["cam0"]
    # An instance the list does not name keeps the detector section's cameras.
    assert _with_instance_cameras(config, "other").detector.cameras == "*"


@pytest.mark.parametrize(
    ("detectors", "services", "reason"),
    [
        (
            [
                {"instance": "a", "cameras": ["cam0", "cam1"]},
                {"instance": "b", "cameras": ["cam1"]},
            ],
            None,
            "camera cam1 is taken by both a and b",
        ),
        (
            [{"instance": "a", "cameras": "*"}, {"instance": "b", "cameras": ["cam2"]}],
            None,
            "camera cam2 is taken by both a and b",
        ),
        ([{"instance": "a", "cameras": ["cam9"]}], None, "a takes cam9, not in `cameras`"),
        (
            [{"instance": "a", "cameras": ["cam0"]}, {"instance": "a", "cameras": ["cam1"]}],
            None,
            "instance names must be unique; repeated: ['a']",
        ),
        (SPLIT, ["camera", "gateway"], "supervisor.services does not list detector"),
        ([], None, "at least 1 item"),
        ([{"instance": "a/b", "cameras": ["cam0"]}], None, "should match pattern"),
    ],
)
def test_config_mistakes_are_refused_with_the_reason(detectors, services, reason):
    with pytest.raises(ValidationError) as error:
        settings(detectors, services)
    assert reason in str(error.value)


def test_a_camera_no_detector_takes_is_warned_of():
    config = settings([{"instance": "det-a", "cameras": ["cam0", "cam2"]}])
    assert config.cameras_without_a_detector() == ["cam1"]
    note = idle_cameras_note(config)
    assert note is not None and "takes camera cam1: its frames reach no detector" in note
    text = summary(config, "x.yaml")
    assert note in text and "1 instance (det-a on cam0, cam2)" in text
    assert settings([{"instance": "all", "cameras": "*"}]).cameras_without_a_detector() == []


def test_health_expects_every_detector_instance():
    expected = HealthSources.from_settings(settings(SPLIT)).expected
    detectors = [e for e in expected if e.service == "detector"]
    assert [(e.instance, e.label) for e in detectors] == [
        ("det-a", "detector-det-a"),
        ("det-b", "detector-det-b"),
    ]
    single = HealthSources.from_settings(FleetSightSettings()).expected
    assert [e.label for e in single if e.service == "detector"] == ["detector"]


def test_the_run_command_line_gives_a_named_detector_its_cameras(monkeypatch, tmp_path):
    """`fleetsight run detector --instance det-b`, as `up` starts it: the service gets det-b's
    cameras (run_service stubbed at the boundary to see what it is handed)."""
    import yaml

    from fleetsight import runner
    from fleetsight.supervisor import commands

    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump({"cameras": CAMERAS, "supervisor": {"detectors": SPLIT}}))
    handed = {}
    monkeypatch.setattr(
        runner, "run_service", lambda service, s, **kw: handed.update(s=s, **kw) or 0
    )
    arguments = argparse.Namespace(
        service="detector", config=str(path), instance="det-b", camera=None
    )
    assert commands._run(arguments) == 0
    assert handed["s"].detector.cameras == ["cam1", "cam2"] and handed["instance"] == "det-b"
    assert runner._camera_scope("detector", _with_instance_cameras(handed["s"], "det-a")) == "cam0"
    assert runner._camera_scope("detector", handed["s"]) == "*"
