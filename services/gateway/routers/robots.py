"""GET /v1/robots, GET and PUT /v1/robots/{name}: the robot registry (types, keypoints,
skeletons, meshes), editable when pose.registry_file is set (registry_store.py).

An edited type reaches the pose service without a restart (it reloads the file); it does not reach
the detector, which finds only the types its model was trained on: every answer says which those
are (``detector``), so a client knows whether a new type will ever be detected.
"""

from __future__ import annotations

import json
from typing import Annotated, Any

from fastapi import APIRouter, Depends, HTTPException, Path, Request
from fastapi.exceptions import RequestValidationError
from pydantic import ValidationError

from fleetsight.robots.registry import RobotRegistry, RobotType
from fleetsight.settings import FleetSightSettings

from ..classes import configured_classes
from ..dependencies import gateway_context, system_settings
from ..docs_examples import ERRORS, _error, inline_refs
from ..errors import BadParameter
from ..registry_store import RegistryConflict, RegistryNotEditable, RegistryStore

router = APIRouter(prefix="/v1/robots", tags=["robots"], responses=ERRORS)
NAME_PATTERN = r"^[A-Za-z0-9_.-]{1,64}$"
RobotName = Annotated[str, Path(pattern=NAME_PATTERN, description="robot type name")]


def registry_store(request: Request) -> RegistryStore:
    return gateway_context(request).registry


def _detector(settings: FleetSightSettings, store: RegistryStore, name: str | None) -> Any:
    """Which types the configured detector finds (None: its model file names them)."""
    classes = configured_classes(settings, store.packaged)
    knows = None if classes is None or name is None else name in classes.values()
    note = (
        "the detector finds only the robot types its model was trained on; a type added or "
        "edited here reaches the pose service (its keypoints and mesh) but no new type is ever "
        "detected before a model trained on it is deployed"
    )
    return {
        "classes": None
        if classes is None
        else [{"class_id": i, "name": n} for i, n in sorted(classes.items())],
        "model": settings.detector.model.type,
        **({"knows_this_type": knows} if name is not None else {}),
        "note": note if classes is not None else note + " (this model names its classes itself)",
    }


def _summary(robot: RobotType) -> dict[str, Any]:
    return {
        "name": robot.name,
        "class_id": robot.class_id,
        "description": robot.description,
        "drive": robot.drive,
        "keypoints": len(robot.keypoints),
        "primitives": len(robot.primitives),
    }


def _current(store: RegistryStore) -> RobotRegistry:
    try:
        return store.current()
    except (OSError, ValidationError, ValueError) as error:
        raise HTTPException(
            status_code=409,
            detail=f"the registry file {store.path} does not load (the pose service keeps its "
            f"last good registry): {error}",
        ) from None


@router.get("", summary="Every robot type in the registry, and which ones the detector finds")
def list_robots(
    store: Annotated[RegistryStore, Depends(registry_store)],
    settings: Annotated[FleetSightSettings, Depends(system_settings)],
) -> dict[str, Any]:
    registry = _current(store)
    return {
        "registry_file": str(store.path) if store.path is not None else None,
        "editable": store.path is not None,
        "robots": [_summary(r) for r in registry.robot_types],
        "detector": _detector(settings, store, None),
    }


@router.get("/{name}", summary="One robot type: keypoints, skeleton, mesh primitives")
def get_robot(
    store: Annotated[RegistryStore, Depends(registry_store)],
    settings: Annotated[FleetSightSettings, Depends(system_settings)],
    name: RobotName,
) -> dict[str, Any]:
    registry = _current(store)
    try:
        robot = registry.by_name(name)
    except KeyError as error:
        raise HTTPException(status_code=404, detail=str(error.args[0])) from None
    return {
        "robot": robot.model_dump(mode="json"),
        "materials": {m: registry.materials[m] for m in {p.material for p in robot.primitives}},
        "detector": _detector(settings, store, name),
    }


_PUT_RESPONSES: dict[int | str, dict[str, Any]] = {
    409: _error("the registry is not editable (no pose.registry_file) or its file is broken"),
    413: _error("the body is larger than gateway.registry_max_bytes"),
}


@router.put(
    "/{name}",
    summary="Add or replace a robot type; the pose service takes it up without a restart",
    responses=_PUT_RESPONSES,
    openapi_extra={
        "requestBody": {
            "required": True,
            "content": {"application/json": {"schema": inline_refs(RobotType.model_json_schema())}},
        }
    },
)
async def put_robot(
    request: Request,
    store: Annotated[RegistryStore, Depends(registry_store)],
    settings: Annotated[FleetSightSettings, Depends(system_settings)],
    name: RobotName,
) -> dict[str, Any]:
    """The body is one robot type (as GET /v1/robots/{name} gives it under ``robot``; its
    materials must be in the registry's palette). A new type takes the next class id; an existing
    type keeps its id. Written to pose.registry_file, which the pose service reloads within about
    a second."""
    robot = _robot_from(await _body(request, gateway_context(request).settings.registry_max_bytes))
    if robot.name != name:
        raise BadParameter("name", f"the path names {name!r} but the body {robot.name!r}")
    try:
        _registry, created = store.put(robot)
    except RegistryNotEditable as error:
        raise HTTPException(status_code=409, detail=str(error)) from None
    except RegistryConflict as error:
        raise BadParameter("body", str(error)) from None
    return {
        "robot": _summary(robot),
        "created": created,
        "registry_file": str(store.path),
        "taken_up_by": "the pose service (PnP-FT), which reloads pose.registry_file within ~1 s",
        "detector": _detector(settings, store, name),
    }


async def _body(request: Request, limit: int) -> bytes:
    declared = request.headers.get("content-length")
    if declared is not None and declared.isdigit() and int(declared) > limit:
        raise HTTPException(status_code=413, detail=f"a robot type is at most {limit} bytes")
    body = b""
    async for chunk in request.stream():
        body += chunk
        if len(body) > limit:
            raise HTTPException(status_code=413, detail=f"a robot type is at most {limit} bytes")
    return body


def _robot_from(body: bytes) -> RobotType:
    try:
        data = json.loads(body)
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise RequestValidationError(
            [{"loc": ("body",), "msg": f"not JSON: {error}", "type": "json_invalid"}]
        ) from None
    try:
        return RobotType.model_validate(data)
    except ValidationError as error:
        raise RequestValidationError(
            [{**e, "loc": ("body", *e["loc"])} for e in error.errors()]
        ) from None
