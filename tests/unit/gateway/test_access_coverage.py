"""With tokens set, every route of the app but /v1/health needs one: enumerated from the app's
own route list, so a route added later without the guard fails here. And the browser's way in:
``/?token=`` once, then a cookie that reads but never changes."""

import re
import time
from pathlib import Path

import pytest
from fastapi.routing import APIRoute, APIWebSocketRoute, iter_route_contexts
from fastapi.testclient import TestClient
from starlette.routing import Mount, Route, WebSocketRoute
from starlette.staticfiles import StaticFiles
from starlette.websockets import WebSocketDisconnect

from fleetsight.gateway.app import create_app
from fleetsight.gateway.auth import COOKIE
from fleetsight.gateway.state import LiveState
from fleetsight.settings import FleetSightSettings

READ, ADMIN = "read-token-cov", "admin-token-cov"
OPEN = {"/v1/health"}


@pytest.fixture
def client(tmp_path):
    settings = FleetSightSettings.model_validate(
        {
            "gateway": {"read_tokens": [READ], "admin_tokens": [ADMIN]},
            "pose": {"registry_file": str(tmp_path / "robots.json")},
        }
    )
    with TestClient(create_app(settings, state=LiveState())) as test_client:
        yield test_client


def _concrete(path: str) -> str:
    """A route's path with a value in each parameter (the guard answers before any parsing)."""
    return re.sub(r"\{[^}]+\}", "1", path)


def _first_file(path: str, app) -> str:
    assert isinstance(app, StaticFiles), f"mount {path}: teach this test its kind"
    directory = Path(str(app.directory))
    name = sorted(p.name for p in directory.iterdir() if p.is_file())[0]
    return f"{path}/{name}"


def _routes(app):
    """(kind, route context) of every route the app serves, included routers flattened (the
    context's path has the router's prefix)."""
    for context in iter_route_contexts(app.routes):
        route = context.original_route
        if isinstance(route, APIWebSocketRoute | WebSocketRoute):
            yield "websocket", context
        elif isinstance(route, APIRoute | Route):
            yield "http", context
        elif isinstance(route, Mount):
            yield "mount", context
        else:
            raise AssertionError(f"{route!r}: a route of a kind this test does not know")


def _http_requests(app) -> list[tuple[str, str]]:
    """(method, path) of every HTTP route and a real file of every mount."""
    requests = []
    for kind, context in _routes(app):
        if kind == "http":
            requests += [(method, _concrete(context.path)) for method in sorted(context.methods)]
        elif kind == "mount":
            requests.append(("GET", _first_file(context.path, context.original_route.app)))
    return requests


def _socket_paths(app) -> list[str]:
    return [_concrete(c.path) for kind, c in _routes(app) if kind == "websocket"]


def test_every_route_but_health_refuses_a_request_without_a_token(client):
    requests = _http_requests(client.app)
    paths = {path for _, path in requests}
    # The enumeration reaches what was open before: pages, docs, the schema, static files.
    assert {"/", "/docs", "/redoc", "/openapi.json", "/metrics", "/v1/tracks"} <= paths
    assert any(p.startswith("/static/") for p in paths)
    assert any(p.startswith("/docs-assets/") for p in paths)
    for method, path in requests:
        answer = client.request(method, path)
        if path in OPEN:
            assert answer.status_code == 200, (method, path)
            continue
        assert answer.status_code == 401, (method, path, answer.status_code)
        assert answer.headers["www-authenticate"].startswith("Bearer"), (method, path)
        if method != "HEAD":
            assert answer.json()["error"] == "unauthorized", (method, path)
        # ... and with a token it is not refused for want of one (the 401 came from the guard).
        token = ADMIN if method not in ("GET", "HEAD", "OPTIONS") else READ
        allowed = client.request(method, path, headers={"Authorization": f"Bearer {token}"})
        assert allowed.status_code not in (401, 403), (method, path, allowed.status_code)


def test_every_stream_refuses_a_socket_without_a_token(client):
    paths = _socket_paths(client.app)
    assert {"/v1/stream/tracks", "/v1/stream/poses"} <= set(paths)
    for path in paths:
        with client.websocket_connect(path) as socket:
            assert socket.receive_json()["error"] == "unauthorized", path
            with pytest.raises(WebSocketDisconnect) as closed:
                socket.receive_json()
        assert closed.value.code == 4401, path


def test_a_browser_opens_a_page_with_the_token_once_then_reads_with_its_cookie(client):
    login = client.get(f"/docs?token={READ}&x=1", follow_redirects=False)
    assert login.status_code == 303 and login.headers["location"] == "/docs?x=1"
    cookie = login.headers["set-cookie"]
    assert cookie.startswith(f"{COOKIE}={READ};")
    assert "HttpOnly" in cookie and "SameSite=strict" in cookie and "Path=/" in cookie
    assert client.get("/", follow_redirects=False).status_code == 200  # the cookie is kept
    client.cookies.clear()
    assert client.get("/").status_code == 401
    client.get(f"/?token={READ}")  # the redirect followed: the page, with the cookie
    for path in ("/", "/static/dashboard.js", "/openapi.json", "/v1/tracks", "/metrics"):
        assert client.get(path).status_code == 200, path
    with client.websocket_connect(
        "/v1/stream/tracks",
        headers={"cookie": f"{COOKIE}={READ}", "origin": "http://testserver"},
    ):
        hub = client.app.state.gateway.hub
        deadline = time.monotonic() + 5
        while hub.client_count != 1:  # served: a refused socket never reaches the hub
            assert time.monotonic() < deadline, "the stream did not take the cookie"
            time.sleep(0.01)


def test_the_cookie_never_changes_anything(client, tmp_path):
    client.get(f"/?token={ADMIN}")  # even an admin token, as a cookie
    robot = client.get("/v1/robots/omni_3wheel").json()["robot"]
    refused = client.put("/v1/robots/omni_3wheel", json=robot)
    assert refused.status_code == 403 and "Authorization header" in refused.json()["message"]
    changed = client.put(
        "/v1/robots/omni_3wheel", json=robot, headers={"Authorization": f"Bearer {ADMIN}"}
    )
    assert changed.status_code == 200


@pytest.mark.parametrize(
    "request_, fragment",
    [
        ({"url": "/?token=guess"}, "not one of"),
        ({"url": "/v1/tracks", "cookies": {COOKIE: "stale-token"}}, "open /?token=<token> again"),
        ({"url": "/v1/tracks", "headers": {"cookie": 'a="unclosed'}}, "open /?token=<token> once"),
        ({"url": "/v1/tracks?token=" + READ}, "bearer token is required"),  # REST: not in a query
    ],
)
def test_refused_logins(client, request_, fragment):
    request_ = dict(request_)
    if "cookies" in request_:
        client.cookies.update(request_.pop("cookies"))
    answer = client.get(**request_, follow_redirects=False)
    assert answer.status_code == 401 and fragment in answer.json()["message"]
