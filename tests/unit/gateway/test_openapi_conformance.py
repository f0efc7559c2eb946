"""The gateway against its own OpenAPI document: schemathesis' CLI (`st run --checks all`, a
bounded number of examples per operation, a fixed seed) on a real uvicorn server with data in
it. Every check: no 5xx, every status code and header documented, responses matching their
schemas, schema-valid requests accepted and schema-violating ones refused, Allow on a 405."""

import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx
import pytest
import uvicorn
from support import free_port

from fleetsight.gateway.app import create_app
from fleetsight.gateway.state import LiveState
from fleetsight.proto.messages import Track, TrackSet, Transform
from fleetsight.settings import FleetSightSettings

CONFIG = Path(__file__).with_name("schemathesis.toml")
MAX_EXAMPLES = 15
SEED = 17


def _tracks(seq: int, capture_ns: int) -> TrackSet:
    return TrackSet(
        camera_id="cam0",
        seq=seq,
        capture_ns=capture_ns,
        tracker="test",
        frame_id="world",
        tracks=[
            Track(
                track_id=i,
                class_id=i % 3,
                class_name=["mecanum_arm", "mecanum_standard", "omni_3wheel"][i % 3],
                state="confirmed",
                pose=Transform(translation_m=[0.1 * seq, i, 0.0], rotation_xyzw=[0, 0, 0, 1]),
                age=seq,
                hits=seq,
                time_since_update=0,
            )
            for i in range(3)
        ],
    )


ADMIN = "conformance-admin-token"


@pytest.fixture(params=["open", "tokens"])
def served(request, tmp_path):
    """The gateway open (no tokens), or with tokens set: schemathesis then sends an admin token,
    and the OpenAPI document declares the bearer scheme."""
    gateway = {"admin_tokens": [ADMIN]} if request.param == "tokens" else {}
    settings = FleetSightSettings.model_validate(
        {"pose": {"registry_file": str(tmp_path / "robots.json")}, "gateway": gateway}
    )
    state = LiveState()
    now = time.time_ns()
    for seq in range(5):
        state.put_tracks(_tracks(seq, now - (5 - seq) * 100_000_000))
    port = free_port()
    server = uvicorn.Server(
        uvicorn.Config(
            create_app(settings, state=state),
            host="127.0.0.1",
            port=port,
            log_level="warning",
            access_log=False,
        )
    )
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 10
    while not server.started and time.monotonic() < deadline:
        time.sleep(0.05)
    assert server.started, "the gateway did not start"
    yield f"http://127.0.0.1:{port}", gateway
    server.should_exit = True
    thread.join(timeout=10)


@pytest.mark.timeout(120)
def test_every_operation_conforms_to_the_openapi_document(served):
    served, gateway = served
    headers = {"Authorization": f"Bearer {ADMIN}"} if gateway else {}
    assert (
        httpx.get(f"{served}/v1/tracks", headers=headers).json()["count"] == 3
    )  # the data is there
    paths = httpx.get(f"{served}/openapi.json", headers=headers).json()["paths"]
    operations = sum(len(methods) for methods in paths.values())
    st = Path(sys.executable).with_name("st")
    result = subprocess.run(
        [
            str(st),
            "--no-color",
            "--config-file",
            str(CONFIG),
            "run",
            f"{served}/openapi.json",
            "--checks",
            "all",
            "--max-examples",
            str(MAX_EXAMPLES),
            "--seed",
            str(SEED),
            *(["--header", f"Authorization: Bearer {ADMIN}"] if gateway else []),
        ],
        capture_output=True,
        text=True,
        timeout=110,
    )
    assert result.returncode == 0, result.stdout[-6000:] + result.stderr[-2000:]
    # Every operation but the endless preview stream (schemathesis.toml).
    assert f"Tested: {operations - 1}" in result.stdout
