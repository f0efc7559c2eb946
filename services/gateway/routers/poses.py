"""GET /v1/poses (the latest PoseSet of every live camera) and /v1/poses/at (every tracked robot
at a past instant, interpolated on SE(3) from the track history)."""

from __future__ import annotations

import time
from typing import Annotated, Any

from fastapi import APIRouter, Depends, Query

from ..conventions import Convention
from ..dependencies import (
    CameraQuery,
    class_filter,
    client_convention,
    gateway_settings,
    live_state,
)
from ..docs_examples import ERRORS, POSES_AT_EXAMPLE, example
from ..params import class_matches, parse_camera
from ..settings import GatewaySettings
from ..state import LiveState
from ..timeparams import MAX_EPOCH_S, MAX_LOOKBACK_S, TIME_DESCRIPTION, instant_ns
from .tracks import stale_rows

router = APIRouter(prefix="/v1/poses", tags=["poses"], responses=ERRORS)


@router.get("", summary="Latest poses per camera")
def list_poses(
    state: Annotated[LiveState, Depends(live_state)],
    settings: Annotated[GatewaySettings, Depends(gateway_settings)],
    convention: Annotated[Convention, Depends(client_convention)],
    classes: Annotated[int | str | None, Depends(class_filter)],
    camera: Annotated[str | None, CameraQuery] = None,
) -> dict[str, Any]:
    """One PoseSet per live camera; ``age_ms`` maps each camera to now - capture of its set;
    silent cameras are listed in ``stale`` instead."""
    camera_id = parse_camera(camera)
    all_sets = {c: s for c, s in state.poses().items() if camera_id is None or c == camera_id}
    stale = stale_rows(state, settings, set(all_sets))
    stale_ids = {row["camera_id"] for row in stale}
    now_ns = time.time_ns()
    sets, ages = [], {}
    for pose_set in all_sets.values():
        if pose_set.camera_id in stale_ids:
            continue
        kept = [p for p in pose_set.poses if class_matches(p.class_id, p.class_name, classes)]
        narrowed = pose_set.model_copy(update={"poses": kept}).model_dump(
            mode="json", by_alias=True
        )
        sets.append(convention.apply(narrowed))
        ages[pose_set.camera_id] = round((now_ns - pose_set.capture_ns) / 1e6, 3)
    return {
        "count": sum(len(s["poses"]) for s in sets),
        "sets": sets,
        "age_ms": ages,
        "stale": stale,
    }


@router.get(
    "/at",
    summary="Every tracked robot at a past instant, interpolated on SE(3)",
    responses={200: example(POSES_AT_EXAMPLE)},
)
def poses_at(
    state: Annotated[LiveState, Depends(live_state)],
    convention: Annotated[Convention, Depends(client_convention)],
    classes: Annotated[int | str | None, Depends(class_filter)],
    t: Annotated[float, Query(ge=-MAX_LOOKBACK_S, le=MAX_EPOCH_S, description=TIME_DESCRIPTION)],
    camera: Annotated[str | None, CameraQuery] = None,
) -> dict[str, Any]:
    """Each track with a pose sample on both sides of ``t`` (within the history,
    gateway.history_s): translation interpolated linearly, rotation by quaternion slerp.
    ``before_ms`` / ``after_ms`` are the distances of the two samples from ``t`` (0 and 0 on an
    exact hit: ``interpolated`` false); ``age_ms`` is now - t. A track alive only before or only
    after ``t`` is left out: the gateway does not extrapolate."""
    now_ns = time.time_ns()
    t_ns = instant_ns(t, now_ns)
    camera_id = parse_camera(camera)
    robots = []
    for found in state.history.poses_at(t_ns):
        before, after = found.before, found.after
        if camera_id is not None and before.camera_id != camera_id:
            continue
        if not class_matches(before.class_id, before.class_name, classes):
            continue
        track = {
            "track_id": before.track_id,
            "class_id": before.class_id,
            "class_name": before.class_name,
            "pose": {"translation_m": found.translation_m, "rotation_xyzw": found.rotation_xyzw},
        }
        robots.append(
            {
                "camera_id": before.camera_id,
                "frame_id": before.frame_id,
                **convention.apply_track(track, before.frame_id),
                "interpolated": before is not after,
                "before_ms": round((t_ns - before.capture_ns) / 1e6, 3),
                "after_ms": round((after.capture_ns - t_ns) / 1e6, 3),
                "age_ms": round((now_ns - t_ns) / 1e6, 3),
            }
        )
    robots.sort(key=lambda r: (r["camera_id"], r["track_id"]))
    return {"t_ns": t_ns, "count": len(robots), "robots": robots}
