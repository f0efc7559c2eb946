"""Tokens and scopes, the WebSocket Origin allow-list, CORS, the loopback rule and TLS."""

import ssl
import subprocess
import threading
import time
from pathlib import Path

import httpx
import pytest
import uvicorn
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect
from support import REPO, free_port

from fleetsight.common.errors import ConfigError
from fleetsight.gateway.app import create_app
from fleetsight.gateway.auth import check_exposure
from fleetsight.gateway.settings import GatewaySettings
from fleetsight.gateway.state import LiveState
from fleetsight.settings import FleetSightSettings

READ, ADMIN = "read-token-1", "admin-token-1"


def client_for(tmp_path=None, **gateway) -> TestClient:
    sections = {"gateway": gateway}
    if tmp_path is not None:
        sections["pose"] = {"registry_file": str(tmp_path / "robots.json")}
    settings = FleetSightSettings.model_validate(sections)
    return TestClient(create_app(settings, state=LiveState()))


def bearer(token):
    return {"Authorization": f"Bearer {token}"}


def test_without_tokens_everything_is_open():
    with client_for() as client:
        assert client.get("/v1/tracks").status_code == 200


def test_tokens_and_scopes(tmp_path):
    with client_for(tmp_path, read_tokens=[READ], admin_tokens=[ADMIN]) as client:
        assert client.get("/v1/health").status_code == 200  # the one open endpoint
        missing = client.get("/v1/tracks")
        assert missing.status_code == 401 and missing.headers["www-authenticate"].startswith(
            "Bearer"
        )
        assert "bearer token is required" in missing.json()["message"]
        wrong = client.get("/v1/tracks", headers=bearer("guess"))
        assert wrong.status_code == 401 and "not one of" in wrong.json()["message"]
        assert client.get("/metrics", headers=bearer(READ)).status_code == 200
        assert client.get("/v1/robots", headers=bearer(ADMIN)).status_code == 200
        robot = client.get("/v1/robots/omni_3wheel", headers=bearer(READ)).json()["robot"]
        refused = client.put("/v1/robots/omni_3wheel", json=robot, headers=bearer(READ))
        assert refused.status_code == 403 and "needs an admin token" in refused.json()["message"]
        assert (
            client.put("/v1/robots/omni_3wheel", json=robot, headers=bearer(ADMIN)).status_code
            == 200
        )
        metrics = client.get("/metrics", headers=bearer(READ)).text
    assert 'fleetsight_http_rejected_total{code="401"} 2.0' in metrics
    assert 'fleetsight_http_rejected_total{code="403"} 1.0' in metrics


def test_the_openapi_document_declares_the_bearer_scheme():
    with client_for(read_tokens=[READ]) as client:
        document = client.get("/openapi.json", headers=bearer(READ)).json()
    assert document["components"]["securitySchemes"]["bearer"]["scheme"] == "bearer"
    assert document["paths"]["/v1/tracks"]["get"]["security"] == [{"bearer": []}]
    assert document["paths"]["/v1/health"]["get"]["security"] == []
    assert {"401", "403"} <= set(document["paths"]["/v1/tracks"]["get"]["responses"])


@pytest.mark.parametrize(
    "path, headers, code, fragment",
    [
        ("/v1/stream/tracks", {}, 4401, "bearer token is required"),
        ("/v1/stream/tracks?token=guess", {}, 4401, "not one of"),
        ("/v1/stream/poses", {"origin": "https://evil.example"}, 4403, "may not open"),
        (f"/v1/stream/tracks?token={READ}", {"origin": "http://elsewhere:8000"}, 4403, "may not"),
    ],
)
def test_websocket_refusals(path, headers, code, fragment):
    with (
        client_for(read_tokens=[READ]) as client,
        client.websocket_connect(path, headers=headers) as socket,
    ):
        error = socket.receive_json()
        assert error["type"] == "error" and fragment in error["message"]
        with pytest.raises(WebSocketDisconnect) as closed:
            socket.receive_json()
        assert closed.value.code == code


@pytest.mark.parametrize(
    "path, headers",
    [
        (f"/v1/stream/tracks?token={READ}", {}),
        ("/v1/stream/tracks", {"authorization": f"Bearer {READ}"}),
        # The dashboard: a page of the gateway's own origin.
        (f"/v1/stream/tracks?token={READ}", {"origin": "http://testserver"}),
        (f"/v1/stream/tracks?token={READ}", {"origin": "http://lab-ui:3000"}),
    ],
)
def test_websocket_accepted(path, headers):
    with client_for(read_tokens=[READ], allowed_origins=["http://lab-ui:3000"]) as client:
        with client.websocket_connect(path, headers=headers):
            hub = client.app.state.gateway.hub
            deadline = time.monotonic() + 5
            while hub.client_count != 1:
                assert time.monotonic() < deadline
                time.sleep(0.01)


def test_without_tokens_a_foreign_page_still_cannot_read_the_streams():
    with (
        client_for() as client,
        client.websocket_connect(
            "/v1/stream/tracks", headers={"origin": "https://evil.example"}
        ) as socket,
    ):
        assert socket.receive_json()["error"] == "forbidden_origin"


def test_cors_follows_the_allow_list():
    with client_for(allowed_origins=["http://lab-ui:3000"]) as client:
        allowed = client.get("/v1/tracks", headers={"origin": "http://lab-ui:3000"})
        other = client.get("/v1/tracks", headers={"origin": "https://evil.example"})
        preflight = client.options(
            "/v1/robots/x",
            headers={"origin": "http://lab-ui:3000", "access-control-request-method": "PUT"},
        )
    assert allowed.headers["access-control-allow-origin"] == "http://lab-ui:3000"
    assert "access-control-allow-origin" not in other.headers
    assert (
        preflight.status_code == 200 and "PUT" in preflight.headers["access-control-allow-methods"]
    )


@pytest.mark.parametrize(
    "gateway, refused",
    [
        ({"host": "127.0.0.1"}, False),
        ({"host": "::1"}, False),
        ({"host": "0.0.0.0"}, True),
        ({"host": "192.168.1.20"}, True),
        ({"host": "0.0.0.0", "read_tokens": [READ]}, False),
        ({"host": "0.0.0.0", "allow_anonymous": True}, False),
    ],
)
def test_a_gateway_open_beyond_loopback_needs_tokens(gateway, refused, caplog):
    settings = GatewaySettings.model_validate(gateway)
    if refused:
        with pytest.raises(ConfigError, match="allow_anonymous"):
            check_exposure(settings)
    else:
        check_exposure(settings)
    if gateway.get("allow_anonymous"):
        assert "WITHOUT AUTHENTICATION" in caplog.text


def test_a_certificate_needs_its_key():
    with pytest.raises(ValueError, match="go together"):
        GatewaySettings(ssl_certfile="x.crt")


def test_tls_with_the_self_signed_example(tmp_path):
    script = REPO / "tools" / "make_self_signed_cert.sh"
    subprocess.run(["sh", str(script), str(tmp_path)], check=True, capture_output=True)
    certificate, key = tmp_path / "gateway.crt", tmp_path / "gateway.key"
    port = free_port()
    app = create_app(FleetSightSettings(), state=LiveState())
    server = uvicorn.Server(
        uvicorn.Config(
            app,
            host="127.0.0.1",
            port=port,
            log_level="warning",
            ssl_certfile=str(certificate),
            ssl_keyfile=str(key),
        )
    )
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    try:
        deadline = time.monotonic() + 10
        while not server.started:
            assert time.monotonic() < deadline, "the TLS gateway did not start"
            time.sleep(0.05)
        trusted = ssl.create_default_context(cafile=str(certificate))
        answer = httpx.get(f"https://127.0.0.1:{port}/v1/health", verify=trusted)
        assert answer.status_code == 200
        with pytest.raises(httpx.ConnectError):  # an unknown certificate is not trusted
            httpx.get(f"https://127.0.0.1:{port}/v1/health")
        with pytest.raises(httpx.RemoteProtocolError):  # plain HTTP is not served
            httpx.get(f"http://127.0.0.1:{port}/v1/health")
    finally:
        server.should_exit = True
        thread.join(timeout=10)
    assert Path(key).stat().st_mode & 0o077 == 0
