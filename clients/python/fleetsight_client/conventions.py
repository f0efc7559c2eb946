"""The gateway's per-client conventions and filters, as query parameters.

FleetSight's native convention is ROS's: world ENU (x east/forward, y north/left, z up), bodies FLU,
metres, quaternions (x, y, z, w). The gateway converts on request (``frame=ned|unity``,
``quaternion=wxyz``, ``units=mm``); nothing else in the pipeline does.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Literal

Frame = Literal["enu", "ned", "unity"]
QuaternionOrder = Literal["xyzw", "wxyz"]
Units = Literal["m", "mm"]


@dataclass(frozen=True)
class Convention:
    frame: Frame = "enu"
    quaternion: QuaternionOrder = "xyzw"
    units: Units = "m"

    def params(self) -> dict[str, str]:
        """Query parameters; none for the native convention's defaults."""
        native = Convention()
        asked = {"frame": self.frame, "quaternion": self.quaternion, "units": self.units}
        return {key: value for key, value in asked.items() if value != getattr(native, key)}


def filter_params(
    *,
    camera: str | None = None,
    class_: int | str | None = None,
    ids: Iterable[int] | None = None,
    ids_name: str = "id",
    max_rate_hz: float | None = None,
    convention: Convention | None = None,
    fields: Iterable[str] | None = None,
) -> dict[str, str]:
    """The query of a request or stream: None leaves a parameter out (the gateway's default).

    ``ids_name``: REST's /v1/tracks calls the id filter ``id``, the stream ``ids``."""
    params: dict[str, str] = {}
    if camera is not None:
        params["camera"] = camera
    if class_ is not None:
        params["class"] = str(class_)
    if ids is not None:
        params[ids_name] = ",".join(str(int(i)) for i in ids)
    if max_rate_hz is not None:
        params["max_rate_hz"] = f"{max_rate_hz:g}"
    if convention is not None:
        params.update(convention.params())
    if fields is not None:
        params["fields"] = ",".join(fields)
    return params
