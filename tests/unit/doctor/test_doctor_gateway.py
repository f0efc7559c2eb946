"""The doctor's gateway check against a small real HTTP server standing in for /v1/health (the
e2e test, tests/e2e/test_doctor.py, asks a real gateway): ok, degraded, down, no health
document, nothing listening; the token from FLEETSIGHT_GATEWAY_TOKEN reaches the server."""

import json
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest
from support import free_port

from fleetsight.doctor.checks import Thresholds, gateway_findings
from fleetsight.doctor.gateway import TOKEN_ENV, check_gateway, gateway_url
from fleetsight.doctor.report import examine
from fleetsight.settings import FleetSightSettings


class Health(BaseHTTPRequestHandler):
    answer: tuple[int, bytes] = (200, b"{}")
    seen: list[dict[str, str]] = []

    def do_GET(self):
        self.seen.append({"path": self.path, "auth": self.headers.get("Authorization", "")})
        code, body = self.answer
        self.send_response(code)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    def log_message(self, *args):
        pass


@pytest.fixture
def server():
    Health.seen = []
    httpd = ThreadingHTTPServer(("127.0.0.1", 0), Health)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    yield httpd
    httpd.shutdown()
    httpd.server_close()


def settings_for(port, **gateway):
    return FleetSightSettings.model_validate({"gateway": {"port": port, **gateway}})


def answer(status, reasons=()):
    return (200, json.dumps({"status": status, "reasons": list(reasons)}).encode())


def test_ok_degraded_and_down(server, monkeypatch):
    monkeypatch.setenv(TOKEN_ENV, "t0k")
    settings = settings_for(server.server_port)
    Health.answer = answer("ok")
    check = check_gateway(settings)
    assert check.reachable and check.status == "ok" and gateway_findings(check) == []
    assert Health.seen[-1] == {"path": "/v1/health", "auth": "Bearer t0k"}
    Health.answer = answer("degraded", ["detector: stale"])
    [finding] = gateway_findings(check_gateway(settings))
    assert (
        finding.check == "gateway" and finding.subject == f"http://127.0.0.1:{server.server_port}"
    )
    assert finding.message == "/v1/health says degraded: detector: stale"
    Health.answer = (503, json.dumps({"status": "down", "reasons": []}).encode())
    [finding] = gateway_findings(check_gateway(settings))
    assert finding.message == "/v1/health says down: no reason given"
    Health.answer = (404, b"<html>not found</html>")
    [finding] = gateway_findings(check_gateway(settings))
    assert "answered 404 without a health document" in finding.message


def test_no_token_is_sent_without_the_variable(server, monkeypatch):
    monkeypatch.delenv(TOKEN_ENV, raising=False)
    Health.answer = answer("ok")
    check_gateway(settings_for(server.server_port))
    assert Health.seen[-1]["auth"] == ""


def test_an_unreachable_gateway_is_a_problem_and_fails_the_report():
    port = free_port()
    settings = FleetSightSettings.model_validate(
        {"gateway": {"port": port}, "zenoh": {"connect": []}}
    )
    report = examine(settings, Thresholds(), 0.1, gateway=True)
    assert not report["ok"] and report["gateway"]["reachable"] is False
    [problem] = [p for p in report["problems"] if p["check"] == "gateway"]
    assert problem["message"].startswith("unreachable: ConnectError")
    assert examine(settings, Thresholds(), 0.1, gateway=False)["gateway"] is None


def test_the_url_of_a_gateway_on_every_interface_is_loopback():
    assert gateway_url(settings_for(8123, host="0.0.0.0", allow_anonymous=True)) == (
        "http://127.0.0.1:8123"
    )
    assert gateway_url(settings_for(8123, host="::", allow_anonymous=True)) == "http://[::1]:8123"
