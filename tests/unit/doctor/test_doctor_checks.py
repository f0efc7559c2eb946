"""The doctor's verdicts on hand-made observations (the e2e test, tests/e2e/test_doctor.py, runs
them on a real pipeline): missing services, degraded states, old data, a camera that stopped,
the clock-offset sign, a calibration_dir file's age, and an endpoint that is no host:port."""

import json
import os
import time

from support import service_status

from fleetsight.doctor.checks import Thresholds, calibration_findings, service_findings
from fleetsight.doctor.probe import Heard, Observation, check_endpoint
from fleetsight.settings import FleetSightSettings


def heard(service, instance, processed=(0, 10), offset_ms=1.0, **update):
    first = service_status(service, instance).model_copy(update={"processed": processed[0]})
    last = service_status(service, instance).model_copy(
        update={"processed": processed[1], **update}
    )
    return Heard(first, last, time.time_ns(), [offset_ms, offset_ms])


def findings(observation, settings=None):
    settings = settings or FleetSightSettings(supervisor={"services": ["tracker"]})
    return {
        (f.check, f.subject): f.message
        for f in service_findings(observation, settings, Thresholds())
    }


def test_missing_degraded_old_data_and_skew():
    observation = Observation(
        2.0,
        {
            ("camera", "c"): heard("camera", "c"),
            ("detector", "d"): heard("detector", "d", state="degraded", detail="weights stale"),
            ("pose", "p"): heard("pose", "p", last_age_ms=2500.0),
            ("tracker", "t"): heard("tracker", "t", offset_ms=-900.0),
        },
        alive=set(),
    )
    found = findings(observation)
    assert found[("state", "detector d")] == "detector d: degraded: weights stale"
    assert "2500 ms old" in found[("data_age", "pose p")]
    assert "about 900 ms ahead of this host's" in found[("clock_skew", "tracker t")]
    assert len(found) == 3
    settings = FleetSightSettings(supervisor={"services": ["tracker"]})
    alone = findings(Observation(2.0, {("tracker", "t"): heard("tracker", "t")}, set()), settings)
    assert alone[("missing", "pose")] == (
        "pose: not on Zenoh (needed: the tracker's input is poses)"
    )
    assert {subject for check, subject in alone if check == "missing"} == {
        "camera",
        "detector",
        "pose",
    }


def test_a_camera_without_frames_is_the_stalled_stage_not_the_rest():
    observation = Observation(
        2.0,
        {
            ("camera", "c"): heard("camera", "c", processed=(5, 5)),
            ("detector", "d"): heard("detector", "d", processed=(5, 5)),
        },
        alive={("camera", "c"), ("detector", "d"), ("pose", "p")},
    )
    found = findings(observation)
    assert found[("stalled", "camera")] == "camera: no frame in 2 s"
    assert "alive, but no status in 2 s" in found[("silent", "pose p")]
    assert not any(check == "stalled" and s != "camera" for check, s in found)


def test_a_calibration_dir_file_is_judged_by_its_created_or_its_age(tmp_path):
    settings = FleetSightSettings(
        cameras=[{"id": "a"}, {"id": "b"}, {"id": "c"}], pose={"calibration_dir": str(tmp_path)}
    )
    (tmp_path / "a.json").write_text(json.dumps({"created": "2019-05-01T00:00:00"}))
    (tmp_path / "b.json").write_text(json.dumps({}))
    old = time.time() - 400 * 86400
    os.utime(tmp_path / "b.json", (old, old))
    (tmp_path / "c.json").write_text(json.dumps({}))
    found = {f.subject: f.message for f in calibration_findings(settings, Thresholds())}
    assert set(found) == {"a", "b"} and "400 days old" in found["b"]


def test_endpoint_probe_reasons():
    assert check_endpoint("tcp/localhost").error == "not host:port"
    assert check_endpoint("udp/127.0.0.1:7447").reachable is None
    assert "not resolved" in check_endpoint("tcp/no-such-host.invalid:7447").error


def test_a_router_open_to_anyone_beyond_loopback_is_a_problem():
    from fleetsight.doctor.checks import exposure_findings

    open_router = FleetSightSettings.model_validate({"router": {"listen": ["tcp/0.0.0.0:7447"]}})
    [finding] = exposure_findings(open_router)
    assert (finding.check, finding.subject) == ("exposure", "router")
    assert "INSECURE" in finding.message and "0.0.0.0:7447" in finding.message
    assert exposure_findings(FleetSightSettings()) == []
