"""Who may read and change what: bearer tokens with two scopes, an Origin allow-list, and the
rule that a gateway open beyond loopback has tokens.

* With no token configured the gateway is open (on loopback only, unless allow_anonymous).
* With any token configured, every request needs one except /v1/health: the API, the streams, the
  dashboard page and its files, the API docs and the OpenAPI document (a route added later is
  guarded too: the guard sits in front of the router). Where the token may come from:
  ``Authorization: Bearer <token>`` on anything; ``?token=<token>`` on a WebSocket and the camera
  preview (a browser cannot set headers on a WebSocket or an ``<img>``); and in a browser, a
  cookie. Opening a page (``/``, ``/docs``, ``/redoc``) with ``?token=<token>`` answers 303 back
  to the page without it and sets the ``fleetsight_token`` cookie (HttpOnly, SameSite=Strict), so
  the token leaves the address bar and history, and the page's own requests (fetch, WebSocket,
  ``<img>``, its scripts) carry it without the page's script ever holding it.
* A read token reads; an admin token also changes (any method but GET, HEAD and OPTIONS), and a
  change takes its token from the Authorization header only: a browser attaches cookies by
  itself, so a cookie that could change things would let a page of a neighbouring site (same
  host, another port: SameSite does not tell those apart) make the browser do it (CSRF).
* A WebSocket whose handshake carries an ``Origin`` (a browser page) is served only when that
  origin is the gateway's own (its dashboard) or in ``allowed_origins``: otherwise any page open
  in the lab's browser could read the streams (cross-site WebSocket hijacking), the cookie
  included. CORS for the REST API follows the same list (CORSMiddleware, added in app.py).

Refusals: HTTP 401 (no or unknown token, with ``WWW-Authenticate: Bearer``) or 403 (read token or
cookie on a change), a JSON body naming the problem; WebSocket: accepted, one
``{"type": "error"}`` message, then close code 4401 (token) or 4403 (scope or Origin).
"""

from __future__ import annotations

import hmac
import ipaddress
import json
import logging
from dataclasses import dataclass
from http.cookies import CookieError, SimpleCookie
from typing import Literal
from urllib.parse import parse_qsl, quote, unquote, urlencode, urlsplit

from starlette.responses import JSONResponse, Response
from starlette.types import ASGIApp, Receive, Scope, Send

from fleetsight.common.errors import ConfigError

from .settings import GatewaySettings

Scope_ = Literal["read", "admin"]
TokenSource = Literal["header", "query", "cookie"]
PUBLIC_PATHS = frozenset({"/v1/health"})
PAGE_PATHS = frozenset({"/", "/docs", "/redoc"})
"""Pages a person opens in a browser: ``?token=`` on them sets the cookie (303 to the page)."""
COOKIE = "fleetsight_token"
QUERY_TOKEN_SUFFIX = "/preview.mjpg"
READ_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
WS_UNAUTHORIZED = 4401
WS_FORBIDDEN = 4403
_REQUIRED = (
    "a bearer token is required (Authorization: Bearer <token>; WebSocket and the preview: or "
    "?token=<token>; in a browser, open /?token=<token> once)"
)
log = logging.getLogger("fleetsight.gateway")


@dataclass(frozen=True)
class Refusal:
    status: int
    error: str
    message: str


@dataclass(frozen=True)
class Credential:
    token: str
    source: TokenSource


class Access:
    """The tokens and origins of one gateway, checked per request."""

    def __init__(self, settings: GatewaySettings) -> None:
        self._tokens: list[tuple[bytes, Scope_]] = [
            (t.get_secret_value().encode(), "admin") for t in settings.admin_tokens
        ] + [(t.get_secret_value().encode(), "read") for t in settings.read_tokens]
        self.origins = frozenset(o.rstrip("/") for o in settings.allowed_origins)

    @property
    def enabled(self) -> bool:
        return bool(self._tokens)

    def scope_of(self, token: str) -> Scope_ | None:
        """The token's scope; every configured token is compared (in constant time each)."""
        found: Scope_ | None = None
        given = token.encode()
        for known, scope in self._tokens:
            if hmac.compare_digest(known, given) and found != "admin":
                found = scope
        return found

    def check_token(self, credential: Credential | None, method: str, path: str) -> Refusal | None:
        if not self.enabled or path in PUBLIC_PATHS:
            return None
        if credential is None or not credential.token:
            return Refusal(401, "unauthorized", _REQUIRED)
        scope = self.scope_of(credential.token)
        if scope is None:
            where = (
                f"the {COOKIE} cookie holds a token that is not one of the gateway's (open "
                "/?token=<token> again)"
                if credential.source == "cookie"
                else "the bearer token is not one of the gateway's"
            )
            return Refusal(401, "unauthorized", where)
        if method in READ_METHODS:
            return None
        if credential.source == "cookie":
            return Refusal(
                403,
                "forbidden",
                f"{method} takes its token from the Authorization header, not the {COOKIE} "
                "cookie (a browser sends cookies by itself: a neighbouring site could use it)",
            )
        if scope != "admin":
            return Refusal(403, "forbidden", f"{method} needs an admin token; this one may read")
        return None

    def check_origin(self, origin: str | None, host: str | None) -> Refusal | None:
        """A browser's WebSocket: its page's origin must be ours or an allowed one."""
        if origin is None:
            return None
        if origin.rstrip("/") in self.origins:
            return None
        if host is not None and origin != "null" and urlsplit(origin).netloc == host:
            return None
        allowed = ", ".join(sorted(self.origins)) or "none besides the gateway's own"
        return Refusal(
            403,
            "forbidden_origin",
            f"Origin {origin} may not open the streams (gateway.allowed_origins: {allowed})",
        )


class AccessGuard:
    """ASGI middleware applying Access to every HTTP request and WebSocket handshake."""

    def __init__(self, app: ASGIApp, access: Access) -> None:
        self.app = app
        self.access = access

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        headers = _headers(scope)
        credential = _credential(scope, headers) if self.access.enabled else None
        refusal = None
        if scope["type"] == "websocket":
            refusal = self.access.check_origin(headers.get("origin"), headers.get("host"))
        method = scope.get("method", "GET")
        refusal = refusal or self.access.check_token(credential, method, scope["path"])
        if refusal is None:
            if credential is not None and _is_login(scope, credential, method):
                await _login(scope, credential.token)(scope, receive, send)
            else:
                await self.app(scope, receive, send)
            return
        _count(scope, refusal)
        if scope["type"] == "http":
            extra = (
                {"WWW-Authenticate": 'Bearer realm="fleetsight"'} if refusal.status == 401 else {}
            )
            body = {"error": refusal.error, "message": refusal.message}
            await JSONResponse(body, status_code=refusal.status, headers=extra)(
                scope, receive, send
            )
        else:
            await _refuse_socket(receive, send, refusal)


def _headers(scope: Scope) -> dict[str, str]:
    return {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope["headers"]}


def _credential(scope: Scope, headers: dict[str, str]) -> Credential | None:
    """The request's token and where it came from: the Authorization header first, then
    ``?token=`` where a browser cannot send headers (a WebSocket, the preview's ``<img>``) or
    opens a page, then the cookie."""
    token = _bearer(headers.get("authorization"))
    if token is not None:
        return Credential(token, "header")
    path = scope["path"]
    if scope["type"] == "websocket" or path.endswith(QUERY_TOKEN_SUFFIX) or path in PAGE_PATHS:
        query = dict(parse_qsl(scope.get("query_string", b"").decode("latin-1")))
        if "token" in query:
            return Credential(query["token"], "query")
    cookie = headers.get("cookie")
    if cookie:
        try:
            morsel = SimpleCookie(cookie).get(COOKIE)
        except CookieError:
            morsel = None  # a malformed Cookie header: as if none (the others are not ours)
        if morsel is not None:
            return Credential(unquote(morsel.value), "cookie")
    return None


def _is_login(scope: Scope, credential: Credential, method: str) -> bool:
    return (
        scope["type"] == "http"
        and credential.source == "query"
        and method == "GET"
        and scope["path"] in PAGE_PATHS
    )


def _login(scope: Scope, token: str) -> Response:
    """303 back to the page without ``token`` in its query, setting the cookie."""
    query = [
        (k, v)
        for k, v in parse_qsl(scope.get("query_string", b"").decode("latin-1"))
        if k != "token"
    ]
    root, path = str(scope.get("root_path", "")).rstrip("/"), scope["path"]
    if not path.startswith(root + "/"):  # servers differ on whether path includes root_path
        path = root + path
    location = path + (f"?{urlencode(query)}" if query else "")
    response = Response(status_code=303, headers={"Location": location})
    response.set_cookie(
        COOKIE,
        quote(token, safe=""),
        path="/",
        httponly=True,
        samesite="strict",
        secure=scope.get("scheme") == "https",
    )
    return response


def _bearer(header: str | None) -> str | None:
    if header is None:
        return None
    kind, _, value = header.partition(" ")
    return value.strip() if kind.lower() == "bearer" else None


def _count(scope: Scope, refusal: Refusal) -> None:
    context = getattr(getattr(scope.get("app"), "state", None), "gateway", None)
    metrics = getattr(context, "metrics", None)
    if metrics is None:
        return
    if scope["type"] == "http":
        metrics.http_rejected.labels(str(refusal.status)).inc()
    else:
        metrics.ws_refused.labels(refusal.error).inc()


async def _refuse_socket(receive: Receive, send: Send, refusal: Refusal) -> None:
    message = await receive()  # websocket.connect
    if message["type"] != "websocket.connect":
        return
    await send({"type": "websocket.accept"})
    body = {"type": "error", "error": refusal.error, "message": refusal.message}
    await send({"type": "websocket.send", "text": json.dumps(body)})
    code = WS_UNAUTHORIZED if refusal.status == 401 else WS_FORBIDDEN
    await send({"type": "websocket.close", "code": code, "reason": refusal.message[:120]})


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False  # a host name: it may resolve to anything


def check_exposure(settings: GatewaySettings) -> None:
    """Refuse to serve a non-loopback interface without tokens unless allow_anonymous; say it
    loudly when allowed."""
    if is_loopback(settings.host) or settings.read_tokens or settings.admin_tokens:
        return
    what = f"gateway.host {settings.host!r} is reachable from other machines"
    if not settings.allow_anonymous:
        raise ConfigError(
            f"{what} and no token is set: anyone on the network could read every pose and edit "
            "the robot registry. Set gateway.read_tokens / admin_tokens (or "
            "FLEETSIGHT_GATEWAY__READ_TOKENS), or gateway.allow_anonymous: true to serve it "
            "open anyway"
        )
    log.warning(
        "!!! %s and serves WITHOUT AUTHENTICATION (gateway.allow_anonymous: true): anyone on "
        "the network can read every pose and edit the robot registry !!!",
        what,
    )
