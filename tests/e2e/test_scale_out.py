"""Scale-out on loopback, every service its own `fleetsight run` process: two routers peered with
each other (one per "host"), and two cameras shared by two detector processes."""

import json
import subprocess
import sys
import time

import httpx
import pytest
import yaml
from service_processes import ServiceProcesses, wait_until
from support import SIMPLE_PIPELINE, clean_environment, free_port

pytestmark = pytest.mark.timeout(150)


def _tracks_by_camera(url: str) -> dict[str, int]:
    try:
        sets = httpx.get(f"{url}/v1/tracks", timeout=2).json()["sets"]
    except httpx.HTTPError:
        return {}
    return {s["camera_id"]: len(s["tracks"]) for s in sets if s["tracks"]}


def _health(url: str) -> dict[tuple[str, str], dict]:
    rows = httpx.get(f"{url}/v1/health", timeout=2).json()["services"]
    return {(r["service"], r["instance"]): r["status"] for r in rows if r["status"]}


def _write(folder, **sections):
    config = {**SIMPLE_PIPELINE, "status_period_s": 0.25, **sections}
    (folder / "fleetsight.yaml").write_text(yaml.safe_dump(config))


def test_services_on_two_peered_routers_form_one_pipeline(tmp_path):
    """Host A: a router, the camera and the detector. Host B: its own router, peered with A's,
    and pose, tracker and gateway. Tracks reach B's gateway: one pipeline across the routers."""
    port_a, port_b, http = free_port(), free_port(), free_port()
    _write(tmp_path, gateway={"port": http})
    on_a = {"FLEETSIGHT_ZENOH__CONNECT": json.dumps([f"tcp/127.0.0.1:{port_a}"])}
    on_b = {"FLEETSIGHT_ZENOH__CONNECT": json.dumps([f"tcp/127.0.0.1:{port_b}"])}
    processes = ServiceProcesses(tmp_path)
    try:
        processes.start(
            "router",
            name="router-a",
            port=port_a,
            env={"FLEETSIGHT_ROUTER__LISTEN": json.dumps([f"tcp/127.0.0.1:{port_a}"])},
        )
        processes.start(
            "router",
            name="router-b",
            port=port_b,
            env={
                "FLEETSIGHT_ROUTER__LISTEN": json.dumps([f"tcp/127.0.0.1:{port_b}"]),
                "FLEETSIGHT_ROUTER__CONNECT": json.dumps([f"tcp/127.0.0.1:{port_a}"]),
            },
        )
        for service in ("pose", "tracker", "gateway"):
            processes.start(service, "--instance", service, env=on_b)
        processes.start("detector", "--instance", "detector", env=on_a)
        processes.start("camera", "--camera", "cam0", env=on_a)
        url = f"http://127.0.0.1:{http}"
        wait_until(
            lambda: _tracks_by_camera(url).get("cam0"), 60, "cam0 tracks on B", processes.logs
        )
        # From host B, the clock of every instance on A and B: one network for pings too.
        clocks = subprocess.run(
            [
                sys.executable,
                "-m",
                "fleetsight.cli",
                "clocks",
                "--config",
                "fleetsight.yaml",
                "--json",
            ],
            cwd=tmp_path,
            env=dict(clean_environment(), **on_b),
            capture_output=True,
            text=True,
            timeout=30,
        )
        answered = {json.loads(line)["service"] for line in clocks.stdout.splitlines()}
        assert {"camera", "detector", "pose", "gateway"} <= answered, clocks.stdout + clocks.stderr
        assert clocks.returncode == 0, clocks.stdout  # one machine: no offset beyond 5 ms

        def health_clocks() -> set[str]:
            clocks = httpx.get(f"{url}/v1/health", timeout=2).json()["clocks"]
            return {o["service"] for o in clocks["offsets"]} if clocks else set()

        # The gateway's /v1/health: the same offsets, measured from B.
        wait_until(lambda: {"camera", "detector"} <= health_clocks(), 20, "clocks in /v1/health")
    finally:
        processes.close()


def test_two_detectors_share_two_cameras(tmp_path):
    """cam0 at 4 fps goes to det-a, cam1 at 16 fps to det-b (each configured with its own
    camera); the rates each detector reports show it took only its own camera, and the tracks
    keep both camera ids."""
    port, http = free_port(), free_port()
    cameras = [
        {"id": "cam0", "source": {"type": "synthetic", "fps": 4, "seed": 1}},
        {"id": "cam1", "source": {"type": "synthetic", "fps": 16, "seed": 2}},
    ]
    _write(
        tmp_path,
        cameras=cameras,
        router={"listen": [f"tcp/127.0.0.1:{port}"]},
        zenoh={"connect": [f"tcp/127.0.0.1:{port}"]},
        gateway={"port": http},
    )
    processes = ServiceProcesses(tmp_path)
    try:
        processes.start("router", port=port)
        for instance, camera in (("det-a", "cam0"), ("det-b", "cam1")):
            only = {"FLEETSIGHT_DETECTOR__CAMERAS": json.dumps([camera])}
            processes.start("detector", "--instance", instance, name=instance, env=only)
        for service in ("pose", "tracker", "gateway"):
            processes.start(service, "--instance", service)
        for camera in ("cam0", "cam1"):
            processes.start("camera", "--camera", camera, name=camera)
        url = f"http://127.0.0.1:{http}"
        wait_until(
            lambda: {"cam0", "cam1"} <= set(_tracks_by_camera(url)),
            60,
            "tracks of both cameras",
            processes.logs,
        )

        def rates() -> dict[str, float]:
            health = _health(url)
            return {i: health[("detector", i)]["fps"] for i in ("det-a", "det-b")}

        # A detector serving both cameras would run at about 20 fps.
        wait_until(
            lambda: 2 <= rates()["det-a"] <= 7 and 10 <= rates()["det-b"] <= 19,
            20,
            "each detector at its own camera's rate",
            lambda: f"rates {rates()}\n{processes.logs()}",
        )
        # The containers' healthcheck, on det-a's process: it reads what runs from the command line.
        (_, det_a, _) = next(p for p in processes.running if p[0] == "det-a")
        health = subprocess.run(
            [sys.executable, "-m", "fleetsight.cli", "healthcheck", "--pid", str(det_a.pid)],
            cwd=tmp_path,
            env=clean_environment(),
            capture_output=True,
            text=True,
            timeout=30,
        )
        assert health.returncode == 0 and "detector det-a is running" in health.stdout, health
    finally:
        processes.close()


def _arena_camera(camera_id: str, seed: int, fps: float, **pose) -> dict:
    """A simulated arena camera at a low rate: two torch detectors (about 16 ms a frame each
    alone) keep up on a shared 2-core machine, with the cameras' rendering beside them."""
    arena = {"seed": seed, "fps": fps, **pose}
    return {"id": camera_id, "source": {"type": "sim", "arena": arena}}


def _intake(system) -> tuple[float, dict[str, int]]:
    """Per detector instance: frames it received so far (processed, or replaced by a newer one
    before use), whatever its speed."""
    rows = system.get("/v1/health")["services"]
    return time.monotonic(), {
        r["instance"]: r["status"]["processed"] + r["status"]["dropped"]
        for r in rows
        if r["service"] == "detector" and r["status"]
    }


def test_up_runs_two_detectors_each_on_its_own_arena_camera(system_factory):
    """`fleetsight up` with `supervisor.detectors`: two arena cameras (own seeds, own poses, 3
    and 6 fps), two keypoint-network detector processes each taking one; tracks keep both camera
    ids at the gateway, each detector's status names its own camera, and each receives its own
    camera's rate (one taking both would receive about 9 frames a second)."""
    system = system_factory(
        cameras=[
            _arena_camera("cam0", 1, 3.0),
            _arena_camera("cam1", 2, 6.0, camera={"yaw_deg": 30.0, "x_m": 0.2}),
        ],
        detector={"model": {"type": "network"}},
        pose={"solver": {"type": "pnp_ft"}},
        supervisor={
            "detectors": [
                {"instance": "det-a", "cameras": ["cam0"]},
                {"instance": "det-b", "cameras": ["cam1"]},
            ]
        },
    )
    system.wait_for(
        lambda: {"cam0", "cam1"} <= set(_tracks_by_camera(system.url)),
        40,
        "tracks of both arena cameras",
    )

    def detectors() -> dict[str, dict]:
        rows = system.get("/v1/health")["services"]
        return {r["instance"]: r for r in rows if r["service"] == "detector"}

    rows = system.wait_for(
        lambda: (d := detectors()) and all(r["state"] == "running" for r in d.values()) and d,
        15,
        "both detectors running",
    )
    assert set(rows) == {"det-a", "det-b"}  # two processes, no third one
    assert rows["det-a"]["status"]["camera_id"] == "cam0"
    assert rows["det-b"]["status"]["camera_id"] == "cam1"
    assert rows["det-a"]["status"]["pid"] != rows["det-b"]["status"]["pid"]
    assert rows["det-a"]["supervisor"]["name"] == "detector-det-a"
    start, before = _intake(system)
    time.sleep(4)
    end, after = _intake(system)
    rate = {i: (after[i] - before[i]) / (end - start) for i in ("det-a", "det-b")}
    assert 2.0 <= rate["det-a"] <= 4.5 and 4.5 <= rate["det-b"] <= 7.5, rate
    for row in detectors().values():
        status = row["status"]
        assert status["processed"] > 0 and status["rejected"] == 0 and status["errors"] == 0
