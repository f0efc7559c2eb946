"""The secure deployment (deploy/fleetsight-secure.yaml) on loopback: a real router process with
TLS, user/password authentication and the example access-control policy, a real detector process,
and test-only credentials made by deploy/certs/make-test-ca.sh into tmp_path."""

import contextlib
import os
import shutil
import signal
import subprocess
import time

import pytest
import yaml
from service_processes import ServiceProcesses, synthetic_frame, wait_until
from support import REPO, SIMPLE_PIPELINE, RunningSystem, descendants, free_port

from fleetsight.common.errors import TransportError
from fleetsight.common.settings import ZenohSettings
from fleetsight.common.zenoh_session import open_session
from fleetsight.proto import keys
from fleetsight.proto.messages import ServiceStatus

pytestmark = [
    pytest.mark.timeout(120),
    pytest.mark.skipif(shutil.which("openssl") is None, reason="needs openssl for the test CA"),
]


@pytest.fixture(scope="module")
def secure(tmp_path_factory):
    """(folder, port, processes): the router and a detector running the secure config."""
    folder = tmp_path_factory.mktemp("secure")
    subprocess.run(
        ["sh", str(REPO / "deploy/certs/make-test-ca.sh"), str(folder / "certs/test")],
        check=True,
        capture_output=True,
    )
    port = free_port()
    config = yaml.safe_load((REPO / "deploy/fleetsight-secure.yaml").read_text())
    config["router"]["listen"] = [f"tls/127.0.0.1:{port}"]
    config["zenoh"]["connect"] = [f"tls/127.0.0.1:{port}"]
    config.update(
        cameras=[{"id": "cam0", "source": {"type": "synthetic"}}],
        detector={"model": {"type": "colour_blob"}},
        status_period_s=0.25,
    )
    (folder / "fleetsight.yaml").write_text(yaml.safe_dump(config))
    processes = ServiceProcesses(folder)
    processes.start("router", port=port)
    processes.start("detector")
    yield folder, port, processes
    processes.close()


def client(folder, port, user=None, ca=True, **extra) -> ZenohSettings:
    settings = {
        "connect": [f"tls/127.0.0.1:{port}"],
        "tls": {"root_ca_certificate": str(folder / "certs/test/ca.pem")} if ca else {},
        "extra_config": {"connect/timeout_ms": 3000},
        **extra,
    }
    if user:
        settings["auth"] = {
            "user": user,
            "password_file": str(folder / f"certs/test/{user}.password"),
        }
    return ZenohSettings.model_validate(settings)


def test_tls_client_with_the_ca_connects_one_without_is_refused(secure):
    folder, port, _ = secure
    open_session(client(folder, port, user="robot")).close()
    with pytest.raises(TransportError, match="root_ca_certificate"):
        open_session(client(folder, port, user="robot", ca=False))


def test_client_without_credentials_gets_nothing(secure):
    folder, port, _ = secure
    with pytest.raises(TransportError):
        open_session(client(folder, port))  # the TLS link is fine; the router wants a user
    wrong = client(folder, port, user="robot")
    wrong.auth.password_file = str(folder / "certs/test/camera.password")
    with pytest.raises(TransportError):
        open_session(wrong)


def test_subscribe_only_client_cannot_publish_frames(secure):
    folder, port, _ = secure
    gateway = open_session(client(folder, port, user="gateway"))
    statuses: dict[str, ServiceStatus] = {}
    gateway.declare_subscriber(
        keys.ALL_STATUS,
        lambda s: statuses.update(
            {(status := ServiceStatus.model_validate_json(s.payload.to_bytes())).service: status}
        ),
    )
    robot = open_session(client(folder, port, user="robot"))
    tracks: list[str] = []
    # Another session reads tracks (a session's own puts reach its own subscribers directly).
    gateway.declare_subscriber(keys.all_cameras("tracks"), lambda s: tracks.append(str(s.key_expr)))
    camera = open_session(client(folder, port, user="camera"))
    try:
        wait_until(lambda: "detector" in statuses, 20, "the detector's status")
        for seq in range(1, 6):  # the robot network's client: refused by the router
            payload, _, attachment = synthetic_frame("cam0", seq)
            robot.put(keys.data_key("cam0", "frame"), payload, attachment=attachment)
            time.sleep(0.1)
        time.sleep(1.0)  # four status periods
        assert statuses["detector"].processed == 0
        # The control: the same frame from the camera's identity is processed.
        payload, _, attachment = synthetic_frame("cam0", 7)
        # (through a declared publisher, as the camera service sends)
        publisher = camera.declare_publisher(keys.data_key("cam0", "frame"))
        publisher.put(payload, attachment=attachment)
        wait_until(lambda: statuses["detector"].processed >= 1, 10, "the camera's frame processed")
        # And the robot may not publish tracks either (only subscribe to them).
        robot.put(keys.data_key("cam0", "tracks"), b"{}")
        time.sleep(0.3)
        assert tracks == []
    finally:
        for session in (gateway, robot, camera):
            session.close()


def test_the_whole_pipeline_runs_under_the_policy(secure, tmp_path):
    """`fleetsight up` with the secure config: every service, each as its own user, gets the
    tracks through (the policy lets the pipeline work, not only refuses)."""
    folder, _, _ = secure
    port, gateway_port = free_port(), free_port()
    text = (REPO / "deploy/fleetsight-secure.yaml").read_text()
    config = yaml.safe_load(text.replace("certs/test/", f"{folder}/certs/test/"))
    config["router"]["listen"] = [f"tls/127.0.0.1:{port}"]
    config["zenoh"]["connect"] = [f"tls/127.0.0.1:{port}"]
    config.update(SIMPLE_PIPELINE, gateway={"port": gateway_port}, status_period_s=0.25)
    path = tmp_path / "secure.yaml"
    path.write_text(yaml.safe_dump(config))
    system = RunningSystem(path, tmp_path / "up.log", gateway_port, port)
    try:
        system.wait_for(lambda: system.tracks(), 60, "tracks through the secure pipeline")
    finally:
        pids = descendants(system.process.pid)
        system.stop()
        for pid in pids:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)


def test_a_router_open_to_anyone_beyond_loopback_warns_loudly_at_start(tmp_path):
    port = free_port()
    (tmp_path / "fleetsight.yaml").write_text(
        yaml.safe_dump({"router": {"listen": [f"tcp/0.0.0.0:{port}"]}})
    )
    processes = ServiceProcesses(tmp_path)
    try:
        processes.start("router", "--instance", "router", port=port)
        wait_until(lambda: "INSECURE" in processes.logs(), 10, "the warning", processes.logs)
    finally:
        processes.close()
    assert "no authentication" in processes.logs()
