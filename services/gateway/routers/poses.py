"""GET /v1/poses: the latest PoseSet of every camera."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Depends, Query

from ..conventions import Convention
from ..dependencies import class_filter, client_convention, live_state
from ..params import class_matches, parse_camera
from ..state import LiveState

router = APIRouter(prefix="/v1/poses", tags=["poses"])


@router.get("", summary="Latest poses per camera")
def list_poses(
    state: Annotated[LiveState, Depends(live_state)],
    convention: Annotated[Convention, Depends(client_convention)],
    classes: Annotated[int | str | None, Depends(class_filter)],
    camera: Annotated[str | None, Query(description="only this camera")] = None,
) -> dict[str, Any]:
    camera_id = parse_camera(camera)
    sets = []
    for pose_set in state.poses().values():
        if camera_id is not None and pose_set.camera_id != camera_id:
            continue
        kept = [p for p in pose_set.poses if class_matches(p.class_id, p.class_name, classes)]
        narrowed = pose_set.model_copy(update={"poses": kept}).model_dump(
            mode="json", by_alias=True
        )
        sets.append(convention.apply(narrowed))
    return {"count": sum(len(s["poses"]) for s in sets), "sets": sets}
