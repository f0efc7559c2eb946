"""JSON errors for HTTP and WebSocket clients: every 4xx says what was wrong and where; a failure
inside the gateway is a JSON 500 (or close code 1011) with its reason, counted and logged."""

from __future__ import annotations

import json
import logging

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException
from starlette.routing import Match
from starlette.types import ASGIApp, Message, Receive, Scope, Send
from starlette.websockets import WebSocketDisconnect, WebSocketDisconnected

from fleetsight.common.errors import FleetSightError
from fleetsight.common.ratelimit import RateLimitedLog
from fleetsight.common.runtime import StatusCounters

from .conventions import UnconvertibleMessage


class BadParameter(Exception):
    """A query parameter that parsed but makes no sense (e.g. an id list with a word in it)."""

    def __init__(self, parameter: str, message: str) -> None:
        super().__init__(message)
        self.parameter = parameter
        self.message = message


def _count_rejected(request: Request, status_code: int) -> None:
    """fleetsight_http_rejected_total{code} (the app's GatewayMetrics, when it has one)."""
    context = getattr(request.app.state, "gateway", None)
    metrics = getattr(context, "metrics", None)
    if metrics is not None:
        metrics.http_rejected.labels(str(status_code)).inc()


def install_error_handlers(app: FastAPI) -> None:
    @app.exception_handler(RequestValidationError)
    async def _invalid_request(_request: Request, error: RequestValidationError) -> JSONResponse:
        _count_rejected(_request, 422)
        problems = [
            {
                "parameter": ".".join(str(p) for p in e["loc"][1:]) or str(e["loc"][0]),
                "in": str(e["loc"][0]),
                "message": e["msg"],
            }
            for e in error.errors()
        ]
        summary = "; ".join(f"{p['parameter']}: {p['message']}" for p in problems)
        return JSONResponse(
            status_code=422,
            content={"error": "invalid_parameter", "message": summary, "problems": problems},
        )

    @app.exception_handler(BadParameter)
    async def _bad_parameter(_request: Request, error: BadParameter) -> JSONResponse:
        _count_rejected(_request, 400)
        return JSONResponse(
            status_code=400,
            content={
                "error": "invalid_parameter",
                "message": f"{error.parameter}: {error.message}",
                "problems": [
                    {"parameter": error.parameter, "in": "query", "message": error.message}
                ],
            },
        )

    @app.exception_handler(HTTPException)
    async def _http_error(_request: Request, error: HTTPException) -> JSONResponse:
        _count_rejected(_request, error.status_code)
        # The headers travel on: Allow on a 405 (RFC 9110), WWW-Authenticate on a 401.
        headers = dict(error.headers or {})
        if error.status_code == 405:
            headers["Allow"] = ", ".join(_allowed_methods(_request))
        return JSONResponse(
            status_code=error.status_code,
            content={
                "error": _HTTP_ERROR_CODES.get(error.status_code, "http_error"),
                "message": str(error.detail),
            },
            headers=headers,
        )


def _allowed_methods(request: Request) -> list[str]:
    """Every method some route serves at this path: Starlette's 405 names only the first
    matching route's (GET /v1/robots/{name} and PUT /v1/robots/{name} are two routes). Each
    method is tried against every route as the router itself would match it."""
    allowed = []
    for method in _METHODS:
        scope = {**request.scope, "method": method}
        if any(route.matches(scope)[0] == Match.FULL for route in request.app.routes):
            allowed.append(method)
    return allowed


_METHODS = ("GET", "HEAD", "POST", "PUT", "PATCH", "DELETE", "OPTIONS")


_HTTP_ERROR_CODES = {
    401: "unauthorized",
    403: "forbidden",
    404: "not_found",
    405: "method_not_allowed",
    409: "conflict",
    413: "too_large",
}


class RequestFailures:
    """What the gateway does with a failure inside a request or a WebSocket: count it (the
    gateway's ServiceStatus.errors), log it at a limited rate, and give the client a JSON body."""

    def __init__(self, counters: StatusCounters, log: logging.Logger | None = None) -> None:
        self.counters = counters
        self._log = RateLimitedLog(log or logging.getLogger("fleetsight.gateway"))

    def record(self, where: str, error: Exception) -> dict[str, str]:
        """Call inside the ``except`` block (the log keeps the traceback)."""
        self.counters.record_error()
        self._log.exception(f"request:{type(error).__name__}", "%s failed: %r", where, error)
        # Our own errors say what went wrong in words; anything else is named by its type.
        own = isinstance(error, FleetSightError)
        reason = str(error) if own else f"{type(error).__name__}: {error}"
        code = (
            "unconvertible_message" if isinstance(error, UnconvertibleMessage) else "internal_error"
        )
        return {
            "error": code,
            "message": f"{where} failed inside the gateway: {reason[:_MAX_REASON]}",
        }


_MAX_REASON = 300
_INTERNAL_ERROR_CLOSE = 1011  # RFC 6455: the server met a condition that kept it from serving
_MAX_CLOSE_REASON = 120  # a close frame's reason is at most 123 bytes


class FailuresAsJson:
    """ASGI middleware (inside FastAPI's exception handlers' reach: errors with a handler never get
    here): an unhandled exception in a route becomes a JSON 500, in a WebSocket an
    ``{"type": "error", ...}`` message and close code 1011, instead of Starlette's plain-text 500
    and a dropped socket."""

    def __init__(self, app: ASGIApp, failures: RequestFailures) -> None:
        self.app = app
        self.failures = failures

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        started = closed = False

        async def watched_send(message: Message) -> None:
            nonlocal started, closed
            if message["type"] in ("http.response.start", "websocket.accept"):
                started = True
            elif message["type"] in ("websocket.close", "websocket.http.response.start"):
                closed = True
            await send(message)

        try:
            await self.app(scope, receive, watched_send)
        except (WebSocketDisconnect, WebSocketDisconnected):
            return  # the client left: not a failure
        except Exception as error:
            where = f"{scope.get('method', 'WS')} {scope.get('path', '')}"
            body = self.failures.record(where, error)
            if scope["type"] == "http":
                if started:
                    raise  # the headers are out: all that is left is to drop the connection
                await JSONResponse(status_code=500, content=body)(scope, receive, send)
            elif not closed:
                await _close_socket(send, body, accepted=started)


async def _close_socket(send: Send, body: dict[str, str], *, accepted: bool) -> None:
    try:
        if not accepted:
            await send({"type": "websocket.accept"})
        await send({"type": "websocket.send", "text": json.dumps({"type": "error", **body})})
        await send(
            {
                "type": "websocket.close",
                "code": _INTERNAL_ERROR_CLOSE,
                "reason": _clip_utf8(body["message"], _MAX_CLOSE_REASON),
            }
        )
    except OSError:
        pass  # the client is gone already: nothing to tell it


def _clip_utf8(text: str, limit: int) -> str:
    return text.encode()[:limit].decode(errors="ignore")
