"""/v1/health: what the config says should run against what runs (liveliness, statuses and, under
`fleetsight up`, the supervisor's report), through the app the gateway serves."""

import re
import time

import pytest
from fastapi.testclient import TestClient
from support import service_status

from fleetsight.common.supervision import ChildReport, SupervisorReport, write_report
from fleetsight.gateway.app import create_app
from fleetsight.gateway.state import LiveState
from fleetsight.proto.messages import ServiceStatus
from fleetsight.settings import FleetSightSettings

PIPELINE = [("camera", "cam0"), ("detector", "detector"), ("pose", "pose"), ("tracker", "tracker")]
PIPELINE += [("gateway", "gateway")]


def status(service, instance, state="running", detail="", camera="*") -> ServiceStatus:
    return service_status(service, instance, camera=camera, state=state, detail=detail)


def announce(live: LiveState, service, instance, **fields) -> None:
    live.set_alive(service, instance, True)
    camera = instance if service == "camera" else "*"
    live.put_status(status(service, instance, camera=camera, **fields))


def health(settings=None, state=None, report=None, tmp_path=None):
    path = None
    if report is not None:
        path = tmp_path / "children.json"
        write_report(report, path)
    app = create_app(settings or FleetSightSettings(), state=state, supervisor_report=path)
    return TestClient(app).get("/v1/health").json()


def children(**states) -> SupervisorReport:
    """A supervisor report: every pipeline child running unless given another state."""
    rows = []
    for service, instance in [("router", "router"), *PIPELINE]:
        name = f"camera-{instance}" if service == "camera" else service
        rows.append(
            ChildReport(name=name, service=service, instance=instance, state="running", pid=7)
        )
    for service, fields in states.items():
        index = next(i for i, row in enumerate(rows) if row.service == service)
        rows[index] = rows[index].model_copy(update=fields)
    return SupervisorReport(pid=1, children=rows)


def test_every_expected_service_running_is_ok():
    state = LiveState()
    for service, instance in PIPELINE:
        announce(state, service, instance)
    body = health(state=state)
    assert body["status"] == "ok" and body["reasons"] == [] and body["supervised"] is False
    assert [row["service"] for row in body["services"]] == [s for s, _ in PIPELINE]
    row = body["services"][0]
    # The keys that were there before stay, with the same meaning.
    assert {"service", "instance", "alive", "stale", "status_age_s", "status"} <= set(row)
    assert row["alive"] and not row["stale"] and row["status"]["state"] == "running"
    assert row["expected"] and row["state"] == "running" and row["reason"] is None


def test_a_service_the_supervisor_gave_up_on_makes_health_down(tmp_path):
    state = LiveState()
    for service, instance in PIPELINE:
        if service != "detector":
            announce(state, service, instance)
    announce(state, "router", "router")
    reason = (
        "cannot run as configured (exit code 2), not restarted: "
        "detector weights /nonexistent.pt: file not found"
    )
    report = children(detector={"state": "given_up", "pid": None, "exit_code": 2, "reason": reason})
    body = health(state=state, report=report, tmp_path=tmp_path)
    assert body["status"] == "down" and body["supervised"] is True
    assert body["reasons"] == [f"detector: {reason}"]
    (detector,) = [row for row in body["services"] if row["service"] == "detector"]
    assert detector["alive"] is False and detector["status"] is None
    assert detector["state"] == "given_up" and detector["reason"] == f"detector: {reason}"
    assert detector["instance"] == "detector" and detector["supervisor"]["exit_code"] == 2


def test_a_stage_the_config_needs_but_does_not_run_was_never_started():
    state = LiveState()
    for service, instance in PIPELINE:
        if service != "pose":
            announce(state, service, instance)
    settings = FleetSightSettings(
        supervisor={"services": ["camera", "detector", "tracker", "gateway"]}
    )
    body = health(settings, state)
    assert body["status"] == "degraded"
    assert body["reasons"] == [
        "pose: never started (needed: the tracker's input is poses; supervisor.services does not "
        "list it)"
    ]
    # Tracking image boxes needs no pose service: the same processes are then healthy.
    detections = FleetSightSettings(
        supervisor={"services": ["camera", "detector", "tracker", "gateway"]},
        tracker={"input": "detections"},
    )
    assert health(detections, state)["status"] == "ok"


def test_a_listed_service_not_seen_and_not_supervised():
    state = LiveState()
    announce(state, "gateway", "gateway")
    body = health(FleetSightSettings(supervisor={"services": ["tracker", "gateway"]}), state)
    assert body["status"] == "degraded"
    assert body["reasons"] == [
        "camera-cam0: never started (needed: the detector reads the cameras' frames; "
        "supervisor.services does not list it)",
        "detector: never started (needed: the pose service solves the detector's detections; "
        "supervisor.services does not list it)",
        "pose: never started (needed: the tracker's input is poses; supervisor.services does not "
        "list it)",
        "tracker: never started (not seen on Zenoh)",
    ]


@pytest.mark.parametrize(
    "child, state_name, reason",
    [
        (
            {"state": "running", "pid": 42},
            "starting",
            "detector: started (pid 42), not on Zenoh yet",
        ),
        (
            {
                "state": "restarting",
                "restarts": 1,
                "reason": "exited (exit code 1), restarting in 0.5 s: boom",
            },
            "restarting",
            "detector: exited (exit code 1), restarting in 0.5 s: boom",
        ),
        ({"state": "not_started", "pid": None}, "missing", "detector: not started yet"),
    ],
)
def test_what_the_supervisor_knows_of_a_child_not_on_zenoh(tmp_path, child, state_name, reason):
    state = LiveState()
    for service, instance in PIPELINE:
        if service != "detector":
            announce(state, service, instance)
    announce(state, "router", "router")
    body = health(state=state, report=children(detector=child), tmp_path=tmp_path)
    assert body["status"] == "degraded" and body["reasons"] == [reason]
    (detector,) = [row for row in body["services"] if row["service"] == "detector"]
    assert detector["state"] == state_name


def test_the_supervised_router_is_expected_too(tmp_path):
    state = LiveState()
    for service, instance in PIPELINE:
        announce(state, service, instance)
    body = health(state=state, report=children(), tmp_path=tmp_path)
    assert body["status"] == "degraded"
    assert body["reasons"] == ["router: started (pid 7), not on Zenoh yet"]
    announce(state, "router", "router")
    assert health(state=state, report=children(), tmp_path=tmp_path)["status"] == "ok"


def test_live_states_other_than_running():
    state = LiveState()
    for service, instance in PIPELINE:
        announce(state, service, instance)
    announce(state, "camera", "cam0", state="degraded", detail="cannot hold 30 fps")
    announce(state, "detector", "detector", state="starting", detail="")
    state.set_alive("tracker", "tracker", False)
    body = health(state=state)
    assert body["status"] == "degraded"
    assert body["reasons"][:2] == ["camera-cam0: cannot hold 30 fps", "detector: starting"]
    assert body["reasons"][2].startswith("tracker: not alive on Zenoh (last status 0 s ago: ")


def test_a_replaced_instance_does_not_count_but_a_second_unwell_one_does():
    state = LiveState()
    for service, instance in PIPELINE:
        announce(state, service, instance)
    announce(state, "pose", "host-1")
    state.set_alive("pose", "host-1", False)  # stopped by hand, then started again as "pose"
    body = health(state=state)
    assert body["status"] == "ok"
    (old,) = [row for row in body["services"] if row["instance"] == "host-1"]
    assert old["state"] == "gone" and old["expected"]
    announce(state, "pose", "host-2", state="degraded", detail="no calibration")
    assert health(state=state)["reasons"] == ["pose host-2: no calibration"]


def test_an_instance_nobody_expects_still_counts():
    state = LiveState()
    for service, instance in PIPELINE:
        announce(state, service, instance)
    announce(state, "probe", "p1")
    state.set_alive("probe", "p1", False)
    body = health(state=state)
    assert body["status"] == "degraded" and body["reasons"][0].startswith("probe p1: not alive")
    (probe,) = [row for row in body["services"] if row["service"] == "probe"]
    assert probe["expected"] is False


def test_an_unreadable_report_is_as_if_unsupervised(tmp_path):
    state = LiveState()
    for service, instance in PIPELINE:
        announce(state, service, instance)
    path = tmp_path / "children.json"
    path.write_text("{not json")
    app = create_app(FleetSightSettings(), state=state, supervisor_report=path)
    body = TestClient(app).get("/v1/health").json()
    assert body["status"] == "ok" and body["supervised"] is False


def test_a_live_instance_that_stopped_reporting_is_stale():
    state = LiveState()
    for service, instance in PIPELINE:
        announce(state, service, instance)
    time.sleep(0.1)
    body = health(FleetSightSettings(gateway={"alive_timeout_s": 0.05}), state)
    assert body["status"] == "degraded" and len(body["reasons"]) == 5
    # How long exactly depends on the machine's load: only that it says so, in seconds.
    assert re.fullmatch(r"camera-cam0: alive, but no status for \d+\.\d s.*", body["reasons"][0])
    assert all(row["stale"] and row["state"] == "stale" for row in body["services"])
