"""GET /v1/tracks and /v1/tracks/{id}: the latest tracks of every camera."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Depends, HTTPException, Path, Query

from ..conventions import Convention
from ..dependencies import class_filter, client_convention, live_state
from ..params import parse_camera, parse_ids, track_matches
from ..state import LiveState

router = APIRouter(prefix="/v1/tracks", tags=["tracks"])


@router.get("", summary="Latest tracks per camera")
def list_tracks(
    state: Annotated[LiveState, Depends(live_state)],
    convention: Annotated[Convention, Depends(client_convention)],
    classes: Annotated[int | str | None, Depends(class_filter)],
    camera: Annotated[str | None, Query(description="only this camera")] = None,
    id: Annotated[str | None, Query(description="track ids, comma separated")] = None,
) -> dict[str, Any]:
    """One TrackSet per camera (the newest), narrowed to the filters, in the asked convention."""
    camera_id, ids = parse_camera(camera), parse_ids(id)
    sets = []
    for track_set in state.tracks().values():
        if camera_id is not None and track_set.camera_id != camera_id:
            continue
        kept = [t for t in track_set.tracks if track_matches(t, classes, ids)]
        narrowed = track_set.model_copy(update={"tracks": kept}).model_dump(
            mode="json", by_alias=True
        )
        sets.append(convention.apply(narrowed))
    return {"count": sum(len(s["tracks"]) for s in sets), "sets": sets}


@router.get("/{track_id}", summary="One track by id")
def get_track(
    state: Annotated[LiveState, Depends(live_state)],
    convention: Annotated[Convention, Depends(client_convention)],
    track_id: Annotated[int, Path(ge=0, description="track id")],
) -> dict[str, Any]:
    for track_set in state.tracks().values():
        for track in track_set.tracks:
            if track.track_id == track_id:
                return {
                    "camera_id": track_set.camera_id,
                    "seq": track_set.seq,
                    "capture_ns": track_set.capture_ns,
                    "frame_id": track_set.frame_id,
                    "track": convention.apply_track(
                        track.model_dump(mode="json"), track_set.frame_id
                    ),
                }
    raise HTTPException(status_code=404, detail=f"no track with id {track_id} in the latest tracks")
