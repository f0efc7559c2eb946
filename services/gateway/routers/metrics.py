"""GET /metrics: Prometheus' text format (metrics.py lists what is in it)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends
from fastapi.responses import Response

from ..dependencies import gateway_metrics
from ..docs_examples import ERRORS
from ..metrics import CONTENT_TYPE, GatewayMetrics

router = APIRouter(tags=["metrics"], responses={k: ERRORS[k] for k in (401, 403)})
_EXAMPLE = 'fleetsight_ws_clients{stream="tracks"} 3.0\n'


@router.get(
    "/metrics",
    summary="Prometheus metrics: service and stage fps, latency histograms, drops, rejects by "
    "reason, WebSocket clients and their drops (names prefixed fleetsight_)",
    response_class=Response,
    responses={200: {"content": {"text/plain": {"example": _EXAMPLE}}}},
)
def metrics(registry: Annotated[GatewayMetrics, Depends(gateway_metrics)]) -> Response:
    return Response(content=registry.render(), media_type=CONTENT_TYPE)
