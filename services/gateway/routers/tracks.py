"""GET /v1/tracks, /v1/tracks/{id} and /v1/tracks/{id}/history.

The latest tracks of every camera; a camera silent past stale_camera_s is not served as live: its
set moves to ``stale`` (with its age), out of ``sets``. The history comes from the bounded
in-memory TrackHistory (gateway.history_s)."""

from __future__ import annotations

import time
from typing import Annotated, Any

from fastapi import APIRouter, Depends, HTTPException, Path, Query

from ..conventions import Convention
from ..dependencies import (
    CameraQuery,
    IdsQuery,
    class_filter,
    client_convention,
    gateway_settings,
    live_state,
)
from ..docs_examples import ERRORS, TRACK_HISTORY_EXAMPLE, TRACKS_EXAMPLE, example
from ..params import parse_camera, parse_ids, track_matches
from ..settings import GatewaySettings
from ..state import LiveState
from ..timeparams import MAX_EPOCH_S, MAX_LOOKBACK_S, TIME_DESCRIPTION, instant_ns

router = APIRouter(prefix="/v1/tracks", tags=["tracks"], responses=ERRORS)
MAX_TRACK_ID = 2**63 - 1


def stale_rows(state: LiveState, settings: GatewaySettings, cameras: set[str]) -> list[Any]:
    """The cameras among ``cameras`` silent past the timeout, with their data age."""
    fresh = state.freshness(settings.stale_camera_s)
    return [
        {
            "camera_id": camera,
            "last_capture_ns": fresh[camera].capture_ns,
            "age_ms": round(fresh[camera].age_ms, 3),
            "silent_s": round(fresh[camera].silent_s, 3),
        }
        for camera in sorted(cameras)
        if camera in fresh and fresh[camera].stale
    ]


@router.get("", summary="Latest tracks per camera", responses={200: example(TRACKS_EXAMPLE)})
def list_tracks(
    state: Annotated[LiveState, Depends(live_state)],
    settings: Annotated[GatewaySettings, Depends(gateway_settings)],
    convention: Annotated[Convention, Depends(client_convention)],
    classes: Annotated[int | str | None, Depends(class_filter)],
    camera: Annotated[str | None, CameraQuery] = None,
    id: Annotated[str | None, IdsQuery] = None,
) -> dict[str, Any]:
    """One TrackSet per live camera (the newest), narrowed to the filters, in the asked
    convention; ``age_ms`` maps each camera to now - capture of its set; silent cameras are listed
    in ``stale`` instead."""
    camera_id, ids = parse_camera(camera), parse_ids(id)
    all_sets = {c: s for c, s in state.tracks().items() if camera_id is None or c == camera_id}
    stale = stale_rows(state, settings, set(all_sets))
    stale_ids = {row["camera_id"] for row in stale}
    now_ns = time.time_ns()
    sets, ages = [], {}
    for track_set in all_sets.values():
        if track_set.camera_id in stale_ids:
            continue
        kept = [t for t in track_set.tracks if track_matches(t, classes, ids)]
        narrowed = track_set.model_copy(update={"tracks": kept}).model_dump(
            mode="json", by_alias=True
        )
        sets.append(convention.apply(narrowed))
        ages[track_set.camera_id] = round((now_ns - track_set.capture_ns) / 1e6, 3)
    return {
        "count": sum(len(s["tracks"]) for s in sets),
        "sets": sets,
        "age_ms": ages,
        "stale": stale,
    }


TrackId = Annotated[int, Path(ge=0, le=MAX_TRACK_ID, description="track id")]


@router.get("/{track_id}", summary="One track by id, from the latest tracks")
def get_track(
    state: Annotated[LiveState, Depends(live_state)],
    settings: Annotated[GatewaySettings, Depends(gateway_settings)],
    convention: Annotated[Convention, Depends(client_convention)],
    track_id: TrackId,
) -> dict[str, Any]:
    """The track in the newest set that holds it; ``stale`` is true when its camera has been
    silent past stale_camera_s (the track is then the last known one, not a live one)."""
    fresh = state.freshness(settings.stale_camera_s)
    for track_set in state.tracks().values():
        for track in track_set.tracks:
            if track.track_id == track_id:
                freshness = fresh.get(track_set.camera_id)
                return {
                    "camera_id": track_set.camera_id,
                    "seq": track_set.seq,
                    "capture_ns": track_set.capture_ns,
                    "frame_id": track_set.frame_id,
                    "age_ms": round((time.time_ns() - track_set.capture_ns) / 1e6, 3),
                    "stale": bool(freshness and freshness.stale),
                    "track": convention.apply_track(
                        track.model_dump(mode="json"), track_set.frame_id
                    ),
                }
    raise HTTPException(status_code=404, detail=f"no track with id {track_id} in the latest tracks")


TimeQuery = Query(ge=-MAX_LOOKBACK_S, le=MAX_EPOCH_S, description=TIME_DESCRIPTION)


@router.get(
    "/{track_id}/history",
    summary="Where a track was: its samples between since and until",
    responses={200: example(TRACK_HISTORY_EXAMPLE)},
)
def track_history(
    state: Annotated[LiveState, Depends(live_state)],
    settings: Annotated[GatewaySettings, Depends(gateway_settings)],
    track_id: TrackId,
    since: Annotated[float | None, TimeQuery] = None,
    until: Annotated[float | None, TimeQuery] = None,
) -> dict[str, Any]:
    """Samples (pose, box, state, velocity; no covariance) from the in-memory history, which
    keeps gateway.history_s seconds. ``since`` defaults to the start of the history, ``until`` to
    now (since after until: no samples); poses are in FleetSight's native convention (world ENU,
    metres, xyzw)."""
    now_ns = time.time_ns()
    since_ns = instant_ns(since, now_ns) if since is not None else 0
    until_ns = instant_ns(until, now_ns) if until is not None else now_ns
    samples = state.history.samples(track_id, since_ns, until_ns)
    return {
        "track_id": track_id,
        "since_ns": since_ns,
        "until_ns": until_ns,
        "history_s": settings.history_s,
        "count": len(samples),
        "samples": [s.as_json() for s in samples],
    }
