"""Sync and async REST clients of the FleetSight gateway (httpx).

Both share one description of each call (``_Call``: path, query, answer model), so they cannot
drift apart. Errors: GatewayError with the gateway's JSON reason (AuthenticationError for 401 and
403); transport failures are httpx's own (httpx.TransportError), raised as they come.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from types import TracebackType
from typing import Any, Generic, TypeVar

import httpx
from pydantic import TypeAdapter

from fleetsight_client.conventions import Convention, filter_params
from fleetsight_client.errors import AuthenticationError, GatewayError
from fleetsight_client.models import CameraSummary, Health, Poses, TrackLookup, Tracks
from fleetsight_client.streams import PoseStream, StreamOptions, TrackStream

DEFAULT_URL = "http://127.0.0.1:8000"
Answer = TypeVar("Answer")


@dataclass(frozen=True)
class _Call(Generic[Answer]):
    path: str
    parse: TypeAdapter[Answer]
    params: dict[str, str] = field(default_factory=dict)
    key: str | None = None
    """Parse only this key of the JSON answer (e.g. /v1/cameras' "cameras")."""


def _adapter(model: type[Answer]) -> TypeAdapter[Answer]:
    return TypeAdapter(model)


_CAMERAS: TypeAdapter[list[CameraSummary]] = TypeAdapter(list[CameraSummary])


def _headers(token: str | None) -> dict[str, str]:
    return {"Authorization": f"Bearer {token}"} if token else {}


def _check(response: httpx.Response) -> Any:
    """The JSON body of a 2xx answer; GatewayError (with the gateway's reason) otherwise."""
    try:
        body = response.json()
    except ValueError:
        body = None
    if response.is_success:
        return body
    error = body.get("error", "http_error") if isinstance(body, dict) else "http_error"
    message = body.get("message", response.text) if isinstance(body, dict) else response.text
    kind = AuthenticationError if response.status_code in (401, 403) else GatewayError
    raise kind(response.status_code, str(error), str(message), body)


class _Calls:
    """What each endpoint is; shared by both clients."""

    @staticmethod
    def health() -> _Call[Health]:
        return _Call("/v1/health", _adapter(Health))

    @staticmethod
    def cameras() -> _Call[list[CameraSummary]]:
        return _Call("/v1/cameras", _CAMERAS, key="cameras")

    @staticmethod
    def tracks(
        camera: str | None,
        ids: Iterable[int] | None,
        class_: int | str | None,
        convention: Convention | None,
    ) -> _Call[Tracks]:
        params = filter_params(camera=camera, ids=ids, class_=class_, convention=convention)
        return _Call("/v1/tracks", _adapter(Tracks), params)

    @staticmethod
    def track(track_id: int, convention: Convention | None) -> _Call[TrackLookup]:
        params = filter_params(convention=convention)
        return _Call(f"/v1/tracks/{int(track_id)}", _adapter(TrackLookup), params)

    @staticmethod
    def poses(
        camera: str | None, class_: int | str | None, convention: Convention | None
    ) -> _Call[Poses]:
        params = filter_params(camera=camera, class_=class_, convention=convention)
        return _Call("/v1/poses", _adapter(Poses), params)


def _parse(call: _Call[Answer], body: Any) -> Answer:
    return call.parse.validate_python(body[call.key] if call.key else body)


class _Base:
    def __init__(self, url: str, token: str | None, convention: Convention | None) -> None:
        self.url = url.rstrip("/")
        self.token = token
        self.convention = convention
        """The default convention of this client's requests and streams (None: native)."""

    def _convention(self, convention: Convention | None) -> Convention | None:
        return convention if convention is not None else self.convention

    def stream_tracks(
        self,
        *,
        camera: str | None = None,
        ids: Iterable[int] | None = None,
        class_: int | str | None = None,
        max_rate_hz: float | None = None,
        convention: Convention | None = None,
        options: StreamOptions | None = None,
    ) -> TrackStream:
        """WebSocket /v1/stream/tracks as an async iterator of TracksMessage, reconnecting with
        exponential backoff (StreamOptions) when the connection drops."""
        params = filter_params(
            camera=camera,
            ids=ids,
            ids_name="ids",
            class_=class_,
            max_rate_hz=max_rate_hz,
            convention=self._convention(convention),
        )
        return TrackStream(self.url, "tracks", params, self.token, options or StreamOptions())

    def stream_poses(
        self,
        *,
        camera: str | None = None,
        class_: int | str | None = None,
        max_rate_hz: float | None = None,
        convention: Convention | None = None,
        options: StreamOptions | None = None,
    ) -> PoseStream:
        """WebSocket /v1/stream/poses as an async iterator of PosesMessage (see stream_tracks)."""
        params = filter_params(
            camera=camera,
            class_=class_,
            max_rate_hz=max_rate_hz,
            convention=self._convention(convention),
        )
        return PoseStream(self.url, "poses", params, self.token, options or StreamOptions())


class FleetSightClient(_Base):
    """Blocking REST client. Use as a context manager, or call close()."""

    def __init__(
        self,
        url: str = DEFAULT_URL,
        *,
        token: str | None = None,
        convention: Convention | None = None,
        timeout_s: float = 5.0,
        transport: httpx.BaseTransport | None = None,
    ) -> None:
        super().__init__(url, token, convention)
        self._http = httpx.Client(
            base_url=self.url, headers=_headers(token), timeout=timeout_s, transport=transport
        )

    def _get(self, call: _Call[Answer]) -> Answer:
        return _parse(call, _check(self._http.get(call.path, params=call.params)))

    def get_json(self, path: str, params: dict[str, str] | None = None) -> Any:
        """Any GET endpoint's JSON (for endpoints newer than this SDK)."""
        return _check(self._http.get(path, params=params))

    def health(self) -> Health:
        return self._get(_Calls.health())

    def cameras(self) -> list[CameraSummary]:
        return self._get(_Calls.cameras())

    def tracks(
        self,
        *,
        camera: str | None = None,
        ids: Iterable[int] | None = None,
        class_: int | str | None = None,
        convention: Convention | None = None,
    ) -> Tracks:
        return self._get(_Calls.tracks(camera, ids, class_, self._convention(convention)))

    def track(self, track_id: int, *, convention: Convention | None = None) -> TrackLookup:
        return self._get(_Calls.track(track_id, self._convention(convention)))

    def poses(
        self,
        *,
        camera: str | None = None,
        class_: int | str | None = None,
        convention: Convention | None = None,
    ) -> Poses:
        return self._get(_Calls.poses(camera, class_, self._convention(convention)))

    def close(self) -> None:
        self._http.close()

    def __enter__(self) -> FleetSightClient:
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        trace: TracebackType | None,
    ) -> None:
        self.close()


class AsyncFleetSightClient(_Base):
    """asyncio REST client, and the streams. Use with ``async with``, or await aclose()."""

    def __init__(
        self,
        url: str = DEFAULT_URL,
        *,
        token: str | None = None,
        convention: Convention | None = None,
        timeout_s: float = 5.0,
        transport: httpx.AsyncBaseTransport | None = None,
    ) -> None:
        super().__init__(url, token, convention)
        self._http = httpx.AsyncClient(
            base_url=self.url, headers=_headers(token), timeout=timeout_s, transport=transport
        )

    async def _get(self, call: _Call[Answer]) -> Answer:
        return _parse(call, _check(await self._http.get(call.path, params=call.params)))

    async def get_json(self, path: str, params: dict[str, str] | None = None) -> Any:
        return _check(await self._http.get(path, params=params))

    async def health(self) -> Health:
        return await self._get(_Calls.health())

    async def cameras(self) -> list[CameraSummary]:
        return await self._get(_Calls.cameras())

    async def tracks(
        self,
        *,
        camera: str | None = None,
        ids: Iterable[int] | None = None,
        class_: int | str | None = None,
        convention: Convention | None = None,
    ) -> Tracks:
        return await self._get(_Calls.tracks(camera, ids, class_, self._convention(convention)))

    async def track(self, track_id: int, *, convention: Convention | None = None) -> TrackLookup:
        return await self._get(_Calls.track(track_id, self._convention(convention)))

    async def poses(
        self,
        *,
        camera: str | None = None,
        class_: int | str | None = None,
        convention: Convention | None = None,
    ) -> Poses:
        return await self._get(_Calls.poses(camera, class_, self._convention(convention)))

    async def aclose(self) -> None:
        await self._http.aclose()

    async def __aenter__(self) -> AsyncFleetSightClient:
        return self

    async def __aexit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        trace: TracebackType | None,
    ) -> None:
        await self.aclose()


__all__ = ["AsyncFleetSightClient", "FleetSightClient"]
