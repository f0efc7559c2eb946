"""Faults injected into a running `fleetsight up` (real processes, loopback Zenoh, the simple
stages): every service SIGKILLed in turn, the router SIGKILLed, a stage and a camera SIGSTOPped.

Each test is bounded (pytest-timeout) well under a minute; `fleetsight bench faults` measures the
same recoveries on the default models.
"""

from __future__ import annotations

import os
import signal
import time

import httpx
import pytest

pytestmark = pytest.mark.timeout(90)
STAGES = ("camera", "detector", "pose", "tracker", "gateway")


@pytest.fixture(scope="module")
def system(module_systems, tmp_path_factory):
    state_file = tmp_path_factory.mktemp("tracker") / "tracker-state.json"
    running = module_systems.start(
        tracker={"state_file": str(state_file), "state_save_period_s": 0.3},
        gateway={"alive_timeout_s": 2.0},
    )
    running.state_file = state_file
    running.wait_for(lambda: len(_confirmed(running)) == 5, 60, "five confirmed tracks")
    running.wait_for(lambda: len(running.health_pids()) == 6, 20, "six services reporting")
    return running


def _confirmed(system) -> set[int]:
    return {t["track_id"] for t in system.tracks() if t["state"] == "confirmed"}


def _latest(system, field: str) -> int:
    """The camera's latest TrackSet's `field`; -1 while the gateway serves none (it stops
    serving a set as live once it is stale)."""
    sets = system.get("/v1/tracks")["sets"]
    return sets[0][field] if sets else -1


def _seq(system) -> int:
    return _latest(system, "seq")


def _capture_ns(system) -> int:
    return _latest(system, "capture_ns")


def _tracks_flow_after(system, since_ns: int, frames: int = 10) -> None:
    """Tracks of at least `frames` new frames captured after `since_ns` reach the gateway."""
    system.wait_for(lambda: _capture_ns(system) > since_ns, 30, "tracks of a new frame")
    first = _seq(system)
    system.wait_for(lambda: _seq(system) >= first + frames, 20, f"{frames} more frames")


@pytest.mark.parametrize("service", STAGES)
def test_a_sigkilled_service_is_restarted_and_tracks_resume(system, service):
    before_ids = _confirmed(system)
    pid = system.wait_for(lambda: system.health_pids().get(service), 20, f"{service}'s status")
    killed_ns = time.time_ns()
    os.kill(pid, signal.SIGKILL)
    # The gateway answers again (a killed gateway is itself restarted) with a new process.
    system.wait_for(
        lambda: system.health_pids().get(service, pid) != pid, 30, f"a new {service} process"
    )
    _tracks_flow_after(system, killed_ns)
    assert f"{service if service != 'camera' else 'camera-cam0'} exited (killed by SIGKILL)" in (
        system.log()
    )
    # The tracker's IDs survive its own death (the state file) and everyone else's.
    system.wait_for(lambda: len(_confirmed(system)) == 5, 20, "five confirmed tracks again")
    assert _confirmed(system) == before_ids, f"IDs changed after killing the {service}"
    system.wait_for(lambda: system.get("/v1/health")["status"] == "ok", 20, "health ok again")


def test_a_sigkilled_router_is_restarted_and_every_service_reconnects(system):
    pids = system.wait_for(
        lambda: p if len(p := system.health_pids()) == 6 else None, 20, "six services"
    )
    killed_ns = time.time_ns()
    os.kill(pids["router"], signal.SIGKILL)
    degraded = system.wait_for(
        lambda: (h := system.get("/v1/health"))["status"] == "degraded" and h,
        20,
        "health to say degraded while the router is down",
    )
    assert degraded["reasons"], degraded
    _tracks_flow_after(system, killed_ns)
    # The gateway may still list the old router's last status for a moment: wait for the new one.
    after = system.wait_for(
        lambda: (
            p if len(p := system.health_pids()) == 6 and p["router"] != pids["router"] else None
        ),
        30,
        "six services again, with a new router",
    )
    # Only the router was restarted: the others reconnected by themselves, same processes.
    assert after["router"] != pids["router"]
    assert {s: after[s] for s in STAGES} == {s: pids[s] for s in STAGES}
    system.wait_for(lambda: system.get("/v1/health")["status"] == "ok", 20, "health ok again")


@pytest.mark.parametrize(("service", "label"), [("detector", "detector"), ("camera", "cam0")])
def test_a_stopped_process_is_named_in_health_and_recovers(system, service, label):
    """SIGSTOP: the process lives (no restart) but does nothing, as a hung one would."""
    pid = system.wait_for(lambda: system.health_pids().get(service), 20, f"{service}'s status")
    before_ids = _confirmed(system)
    os.kill(pid, signal.SIGSTOP)
    stopped_at = time.monotonic()
    try:
        health = system.wait_for(
            lambda: (h := system.get("/v1/health"))["status"] == "degraded" and h,
            10,
            f"health to notice the stopped {service}",
        )
        noticed_s = time.monotonic() - stopped_at
    finally:
        os.kill(pid, signal.SIGCONT)
    assert noticed_s < 6, f"took {noticed_s:.1f} s to notice"
    assert any(reason.startswith(f"{service}") or label in reason for reason in health["reasons"])
    assert any("no status for" in reason for reason in health["reasons"]), health["reasons"]
    resumed_ns = time.time_ns()
    _tracks_flow_after(system, resumed_ns)
    assert system.health_pids()[service] == pid, "a stopped process is not restarted"
    system.wait_for(lambda: system.get("/v1/health")["status"] == "ok", 20, "health ok again")
    system.wait_for(lambda: len(_confirmed(system)) == 5, 20, "five confirmed tracks again")
    if service == "camera":
        # Its next frame continues where it stopped: the same robots, the same IDs.
        assert _confirmed(system) == before_ids


def test_the_gateway_answers_while_a_stage_is_stopped(system):
    pid = system.wait_for(lambda: system.health_pids().get("tracker"), 20, "the tracker")
    os.kill(pid, signal.SIGSTOP)
    try:
        time.sleep(1.0)
        answer = httpx.get(system.url + "/v1/tracks", timeout=2)
        assert answer.status_code == 200 and answer.json()["count"] == 5
    finally:
        os.kill(pid, signal.SIGCONT)
    _tracks_flow_after(system, time.time_ns())
