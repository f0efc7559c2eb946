"""`fleetsight run <service>`: one service in this process, until SIGINT or SIGTERM.

The service's loop runs on a worker thread; the main thread only waits for a stop signal, so a
signal never lands inside a lock the loop holds.
"""

from __future__ import annotations

import ctypes
import logging
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

from fleetsight.common.errors import FleetSightError
from fleetsight.common.runtime import ServiceRuntime, default_instance_name
from fleetsight.common.settings import SUPERVISOR_PID_ENV
from fleetsight.common.zenoh_session import exposure_warning, open_session

if TYPE_CHECKING:  # building the parser imports this module (for SERVICES), not the settings
    from fleetsight.camera.service import StartCondition
    from fleetsight.camera.settings import CameraSettings
    from fleetsight.settings import FleetSightSettings

SERVICES = ("router", "camera", "detector", "pose", "tracker", "gateway")
_PR_SET_PDEATHSIG = 1

log = logging.getLogger("fleetsight.run")


def run_service(
    service: str, settings: FleetSightSettings, *, instance: str | None, camera_id: str | None
) -> int:
    """Run one service; the process exit code (0 on a requested stop)."""
    _die_with_supervisor()
    if service not in SERVICES:
        raise FleetSightError(f"unknown service {service!r}; services: {', '.join(SERVICES)}")
    if service == "gateway":
        from fleetsight.gateway.server import serve  # imported here: only the gateway needs it

        return serve(settings, instance=instance or default_instance_name())
    if service == "pose":
        from fleetsight.camera.settings import require_calibrations

        # A pose from a guessed camera would be silently wrong.
        require_calibrations(settings.cameras, settings.pose.calibration_dir)
    zenoh_settings = settings.zenoh.for_service(service)
    if service == "router":
        zenoh_settings = settings.router.zenoh_settings(settings.zenoh)
        warning = exposure_warning(zenoh_settings)
        if warning:
            log.warning("%s\n%s\n%s", "!" * 78, warning, "!" * 78)
    try:
        camera = settings.camera(camera_id) if service == "camera" else None
    except ValueError as error:
        raise FleetSightError(str(error)) from error
    stop_requested = _catch_stop_signals()
    with open_session(zenoh_settings) as session:  # closed on the way out, whatever happens
        runtime = ServiceRuntime(
            session,
            service,
            instance or (camera.id if camera else default_instance_name()),
            camera_scope=camera.id if camera else _camera_scope(service, settings),
            status_period_s=settings.status_period_s,
            ingress=settings.ingress,
        )
        loop = service_loop(service, runtime, settings, camera_id)
        runtime.start()
        log.info("%s %s started (pid %d)", service, runtime.instance, os.getpid())
        return _run_until_stopped(loop, runtime, stop_requested)


def _camera_scope(service: str, settings: FleetSightSettings) -> str:
    """The camera its status names: a detector's one camera where it takes one (several
    detectors sharing the cameras, each tells its own), else '*'."""
    cameras = settings.detector.cameras if service == "detector" else "*"
    if isinstance(cameras, list) and len(cameras) == 1:
        return cameras[0]
    return cameras if isinstance(cameras, str) else "*"


def service_loop(
    service: str, runtime: ServiceRuntime, settings: FleetSightSettings, camera_id: str | None
) -> Callable[[], None]:
    """The service built as `fleetsight run` builds it (models loaded, sources opened); its loop,
    not yet running. Any service but the gateway, which serves HTTP instead (gateway.server)."""
    if service == "router":
        return runtime.wait_until_stopped
    if service == "camera":
        from fleetsight.camera.service import CameraService, make_source

        camera = settings.camera(camera_id)
        source = make_source(camera, settings.robot)
        return CameraService(
            runtime, camera, source, start=_file_source_start(settings, camera)
        ).run
    if service == "detector":
        from fleetsight.detector.service import DetectorService

        _export_shipped_onnx_if_needed(settings)
        return DetectorService(runtime, settings.detector, settings.ingress).run
    if service == "pose":
        from fleetsight.camera.calibration import effective_calibration
        from fleetsight.pose.service import PoseService

        calibrations = {camera.id: effective_calibration(camera) for camera in settings.cameras}
        return PoseService(
            runtime, settings.pose, calibrations, settings.robot, settings.ingress
        ).run
    if service == "tracker":
        from fleetsight.tracker.service import TrackerService

        return TrackerService(runtime, settings.tracker, settings.ingress).run
    raise FleetSightError(f"unknown service {service!r}; services: {', '.join(SERVICES)}")


def _export_shipped_onnx_if_needed(settings: FleetSightSettings) -> None:
    """`backend: onnx` without `weights` (the `fast` profile) reads the shipped weights' ONNX
    export; where none exists yet it is written now, once, into the cache (loads torch for
    the export only; fleetsight.detector.onnx_cache)."""
    from fleetsight.detector.settings import NetworkDetectorSettings

    model = settings.detector.model
    if not isinstance(model, NetworkDetectorSettings) or model.backend != "onnx" or model.weights:
        return
    from fleetsight.detector.onnx_cache import cached_export_dir, shipped_onnx_path

    int8 = model.refiner_precision == "int8"
    if shipped_onnx_path(int8) is not None:
        return
    log.info("exporting the shipped detector weights to ONNX into %s (once)", cached_export_dir())
    from fleetsight.detector.export_onnx import export_shipped_to_cache

    log.info("ONNX export ready: %s", export_shipped_to_cache(int8))


def _file_source_start(
    settings: FleetSightSettings, camera: CameraSettings
) -> StartCondition | None:
    """What a file source waits for before its first frame (a live source waits for nothing:
    its frames are now or never); None wait_for means the stages the config runs."""
    from fleetsight.camera.service import StartCondition
    from fleetsight.camera.sources.settings import FileStartSettings

    source = camera.source
    if not isinstance(source, FileStartSettings):
        return None
    wait_for = source.wait_for if source.wait_for is not None else settings.frame_stages()
    return StartCondition(tuple(wait_for), source.start_timeout_s)


def _catch_stop_signals() -> list[int]:
    """From now on SIGINT and SIGTERM only append to the returned list (the main loop checks
    it)."""
    stop_requested: list[int] = []

    def on_signal(signum: int, _frame: object) -> None:
        stop_requested.append(signum)

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    return stop_requested


def _run_until_stopped(
    loop: Callable[[], None], runtime: ServiceRuntime, stop_requested: list[int]
) -> int:
    failure: list[BaseException] = []

    def guarded() -> None:
        try:
            loop()
        except BaseException as error:  # noqa: BLE001 - reported by the main thread
            failure.append(error)

    worker = threading.Thread(target=guarded, name=f"{runtime.service}-worker", daemon=True)
    worker.start()
    while not stop_requested and worker.is_alive():
        time.sleep(0.05)
    runtime.close()
    worker.join(timeout=5)
    if failure:
        error = failure[0]
        if isinstance(error, FleetSightError):
            log.error("%s stopped: %s", runtime.service, error)
        else:
            log.error("%s crashed", runtime.service, exc_info=error)
        return 1
    log.info("%s %s stopped", runtime.service, runtime.instance)
    return 0


def _die_with_supervisor() -> None:
    """Under `fleetsight up`, ask Linux to SIGTERM this process if the supervisor dies.

    Without it a supervisor killed by SIGKILL would leave its children running as orphans.
    """
    supervisor_pid = os.environ.get(SUPERVISOR_PID_ENV)
    if not supervisor_pid or not sys.platform.startswith("linux"):
        return
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    if os.getppid() != int(supervisor_pid):
        # The supervisor died before prctl took effect.
        os._exit(1)
