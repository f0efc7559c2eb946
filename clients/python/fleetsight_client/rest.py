"""Sync and async REST clients of the FleetSight gateway (httpx).

Both share one description of each call (``_Call``: path, query, answer model), so they cannot
drift apart. Errors: GatewayError with the gateway's JSON reason (AuthenticationError for 401 and
403); transport failures are httpx's own (httpx.TransportError), raised as they come.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from types import TracebackType
from typing import Any, Generic, TypeVar, overload
from urllib.parse import quote

import httpx
from pydantic import TypeAdapter

from fleetsight_client.conventions import Convention, filter_params
from fleetsight_client.errors import AuthenticationError, GatewayError
from fleetsight_client.models import (
    CameraInfo,
    CameraSummary,
    Health,
    Poses,
    PosesAt,
    RobotDetail,
    RobotPut,
    Robots,
    TrackHistory,
    TrackLookup,
    Tracks,
)
from fleetsight_client.streams import (
    PartialPoseStream,
    PartialTrackStream,
    PoseStream,
    StreamOptions,
    TrackStream,
)

DEFAULT_URL = "http://127.0.0.1:8000"
Answer = TypeVar("Answer")


@dataclass(frozen=True)
class _Call(Generic[Answer]):
    path: str
    parse: TypeAdapter[Answer]
    params: dict[str, str] = field(default_factory=dict)
    key: str | None = None
    """Parse only this key of the JSON answer (e.g. /v1/cameras' "cameras")."""
    method: str = "GET"
    body: Any = None
    """A JSON body (PUT)."""
    token: str | None = None
    """A token for this call only (e.g. an admin token for PUT), instead of the client's."""

    def request(self, http: httpx.Client | httpx.AsyncClient) -> httpx.Request:
        headers = _headers(self.token) if self.token else None
        return http.build_request(
            self.method, self.path, params=self.params, json=self.body, headers=headers
        )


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

    @staticmethod
    def camera(camera_id: str) -> _Call[CameraInfo]:
        return _Call(f"/v1/cameras/{_quoted(camera_id)}", _adapter(CameraInfo))

    @staticmethod
    def robots() -> _Call[Robots]:
        return _Call("/v1/robots", _adapter(Robots))

    @staticmethod
    def robot(name: str) -> _Call[RobotDetail]:
        return _Call(f"/v1/robots/{_quoted(name)}", _adapter(RobotDetail))

    @staticmethod
    def put_robot(name: str, body: dict[str, Any], token: str | None) -> _Call[RobotPut]:
        path = f"/v1/robots/{_quoted(name)}"
        return _Call(path, _adapter(RobotPut), method="PUT", body=body, token=token)

    @staticmethod
    def track_history(
        track_id: int, since: float | None, until: float | None
    ) -> _Call[TrackHistory]:
        params = {k: _time(v) for k, v in (("since", since), ("until", until)) if v is not None}
        return _Call(f"/v1/tracks/{int(track_id)}/history", _adapter(TrackHistory), params)

    @staticmethod
    def poses_at(
        t: float, camera: str | None, class_: int | str | None, convention: Convention | None
    ) -> _Call[PosesAt]:
        params = {
            "t": _time(t),
            **filter_params(camera=camera, class_=class_, convention=convention),
        }
        return _Call("/v1/poses/at", _adapter(PosesAt), params)


def _time(value: float) -> str:
    """A time parameter: epoch seconds, or seconds relative to now when <= 0."""
    return repr(float(value))


def _quoted(name: str) -> str:
    return quote(name, safe="")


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

    @overload
    def stream_tracks(
        self,
        *,
        camera: str | None = None,
        ids: Iterable[int] | None = None,
        class_: int | str | None = None,
        max_rate_hz: float | None = None,
        convention: Convention | None = None,
        fields: None = None,
        options: StreamOptions | None = None,
    ) -> TrackStream: ...

    @overload
    def stream_tracks(
        self,
        *,
        camera: str | None = None,
        ids: Iterable[int] | None = None,
        class_: int | str | None = None,
        max_rate_hz: float | None = None,
        convention: Convention | None = None,
        fields: Iterable[str],
        options: StreamOptions | None = None,
    ) -> PartialTrackStream: ...

    def stream_tracks(
        self,
        *,
        camera: str | None = None,
        ids: Iterable[int] | None = None,
        class_: int | str | None = None,
        max_rate_hz: float | None = None,
        convention: Convention | None = None,
        fields: Iterable[str] | None = None,
        options: StreamOptions | None = None,
    ) -> TrackStream | PartialTrackStream:
        """WebSocket /v1/stream/tracks as an async iterator of TracksMessage, reconnecting with
        exponential backoff (StreamOptions) when the connection drops.

        ``fields`` (e.g. ``["track_id", "pose"]``) asks the gateway for only those keys of each
        track: the stream then yields PartialTracksMessage, whose tracks are PartialTrack (every
        field optional; the absent ones are None). The set's own fields stay whole."""
        fields = list(fields) if fields is not None else None
        params = filter_params(
            camera=camera,
            ids=ids,
            ids_name="ids",
            class_=class_,
            max_rate_hz=max_rate_hz,
            convention=self._convention(convention),
            fields=fields,
        )
        kind = TrackStream if fields is None else PartialTrackStream
        return kind(self.url, "tracks", params, self.token, options or StreamOptions())

    @overload
    def stream_poses(
        self,
        *,
        camera: str | None = None,
        class_: int | str | None = None,
        max_rate_hz: float | None = None,
        convention: Convention | None = None,
        fields: None = None,
        options: StreamOptions | None = None,
    ) -> PoseStream: ...

    @overload
    def stream_poses(
        self,
        *,
        camera: str | None = None,
        class_: int | str | None = None,
        max_rate_hz: float | None = None,
        convention: Convention | None = None,
        fields: Iterable[str],
        options: StreamOptions | None = None,
    ) -> PartialPoseStream: ...

    def stream_poses(
        self,
        *,
        camera: str | None = None,
        class_: int | str | None = None,
        max_rate_hz: float | None = None,
        convention: Convention | None = None,
        fields: Iterable[str] | None = None,
        options: StreamOptions | None = None,
    ) -> PoseStream | PartialPoseStream:
        """WebSocket /v1/stream/poses as an async iterator of PosesMessage (see stream_tracks;
        with ``fields``, PartialPosesMessage of PartialPose)."""
        fields = list(fields) if fields is not None else None
        params = filter_params(
            camera=camera,
            class_=class_,
            max_rate_hz=max_rate_hz,
            convention=self._convention(convention),
            fields=fields,
        )
        kind = PoseStream if fields is None else PartialPoseStream
        return kind(self.url, "poses", params, self.token, options or StreamOptions())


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
        return _parse(call, _check(self._http.send(call.request(self._http))))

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

    def camera(self, camera_id: str) -> CameraInfo:
        """GET /v1/cameras/{id}: calibration (K, distortion, world pose), fps, data age."""
        return self._get(_Calls.camera(camera_id))

    def robots(self) -> Robots:
        """GET /v1/robots: the registry's types and which the detector finds."""
        return self._get(_Calls.robots())

    def robot(self, name: str) -> RobotDetail:
        return self._get(_Calls.robot(name))

    def put_robot(self, name: str, body: dict[str, Any], *, token: str | None = None) -> RobotPut:
        """PUT /v1/robots/{name} (needs an admin token: ``token`` for this call, else the
        client's). ``body`` is a robot type as robot(name).robot gives it."""
        return self._get(_Calls.put_robot(name, body, token))

    def track_history(
        self, track_id: int, *, since: float | None = None, until: float | None = None
    ) -> TrackHistory:
        """GET /v1/tracks/{id}/history; times are epoch seconds, or seconds relative to now when
        <= 0 (since=-5: the last five seconds)."""
        return self._get(_Calls.track_history(track_id, since, until))

    def poses_at(
        self,
        t: float,
        *,
        camera: str | None = None,
        class_: int | str | None = None,
        convention: Convention | None = None,
    ) -> PosesAt:
        """GET /v1/poses/at: every tracked robot at ``t`` (epoch s, or relative when <= 0),
        interpolated on SE(3)."""
        return self._get(_Calls.poses_at(t, camera, class_, self._convention(convention)))

    def metrics(self) -> str:
        """GET /metrics: the Prometheus text exposition, as text."""
        response = self._http.get("/metrics")
        _check(response)
        return response.text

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
        return _parse(call, _check(await self._http.send(call.request(self._http))))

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

    async def camera(self, camera_id: str) -> CameraInfo:
        return await self._get(_Calls.camera(camera_id))

    async def robots(self) -> Robots:
        return await self._get(_Calls.robots())

    async def robot(self, name: str) -> RobotDetail:
        return await self._get(_Calls.robot(name))

    async def put_robot(
        self, name: str, body: dict[str, Any], *, token: str | None = None
    ) -> RobotPut:
        return await self._get(_Calls.put_robot(name, body, token))

    async def track_history(
        self, track_id: int, *, since: float | None = None, until: float | None = None
    ) -> TrackHistory:
        return await self._get(_Calls.track_history(track_id, since, until))

    async def poses_at(
        self,
        t: float,
        *,
        camera: str | None = None,
        class_: int | str | None = None,
        convention: Convention | None = None,
    ) -> PosesAt:
        return await self._get(_Calls.poses_at(t, camera, class_, self._convention(convention)))

    async def metrics(self) -> str:
        response = await self._http.get("/metrics")
        _check(response)
        return response.text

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
