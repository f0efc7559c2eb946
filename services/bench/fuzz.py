"""`fleetsight bench fuzz`: every subscribed key and the gateway's REST and WebSocket inputs fed
hostile data (fuzz_cases.py), through the services' real message handlers.

Each key's handler runs in this process on a real (isolated, loopback) Zenoh session, as
`fleetsight run` builds it, except the detector's model: the colour-blob detector, since what is
fuzzed is the ingress in front of any model. A case ends accepted, refused with a reason
(MessageRejected, what the service counts in its status) or crashed (any other exception: what the
service would count as an error). After the cases, one valid message must still be accepted.
"""

from __future__ import annotations

import json
import re
import time
from collections import Counter
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from hypothesis import HealthCheck, Phase, Verbosity, given, seed, settings
from hypothesis import strategies as st

from fleetsight.common.calibration import CameraCalibration
from fleetsight.common.errors import MessageRejected
from fleetsight.common.runtime import Handler, InboundSample, ServiceRuntime
from fleetsight.common.settings import ZenohSettings
from fleetsight.common.simple_robot import SimpleRobotModel
from fleetsight.common.zenoh_session import open_session
from fleetsight.detector.service import DetectorService
from fleetsight.detector.settings import ColourBlobSettings, DetectorSettings
from fleetsight.gateway.app import create_app
from fleetsight.gateway.bridge import ZenohBridge
from fleetsight.gateway.state import LiveState
from fleetsight.gateway.streams import Published, StreamClient, StreamHub
from fleetsight.pose.service import PoseService
from fleetsight.pose.settings import PoseSettings
from fleetsight.proto.messages import PoseSet, TrackSet
from fleetsight.settings import FleetSightSettings
from fleetsight.tracker.service import TrackerService
from fleetsight.tracker.settings import TrackerSettings

from . import fuzz_cases as cases

_MAX_CRASH_EXAMPLES = 5


@dataclass
class FuzzTarget:
    """One subscribed key of one service: its cases and the handler they go to."""

    name: str
    key: str
    cases: cases.Sample
    handler: Handler
    good: Callable[[], InboundSample]


@dataclass
class KeyReport:
    name: str
    key: str
    cases: int = 0
    accepted: int = 0
    rejected_by_reason: dict[str, int] = field(default_factory=dict)
    crashes: int = 0
    crash_examples: list[str] = field(default_factory=list)
    good_accepted_after: bool = False
    seconds: float = 0.0
    rss_mb: dict[str, float] = field(default_factory=dict)


def rss_mb() -> float:
    """This process's resident set size now, MiB (Linux /proc)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


@contextmanager
def isolated_session() -> Iterator[Any]:
    """A Zenoh peer session listening on a loopback port of its own, connected to nothing:
    outputs are published for real and reach no one."""
    session = open_session(ZenohSettings(mode="peer", connect=[], listen=["tcp/127.0.0.1:0"]))
    try:
        yield session
    finally:
        session.close()


def service_targets(session: Any) -> list[FuzzTarget]:
    """Every key the detector, pose, tracker and gateway services subscribe to, each behind its
    service's real handler (default settings but the detector's model)."""

    def runtime(service: str) -> ServiceRuntime:
        return ServiceRuntime(session, service, f"fuzz-{service}")

    limits = FleetSightSettings().ingress.max_bytes
    detector = DetectorService(runtime("detector"), DetectorSettings(model=ColourBlobSettings()))
    pose = PoseService(
        runtime("pose"), PoseSettings(), {cases.CAMERA: CameraCalibration()}, SimpleRobotModel()
    )
    tracker = TrackerService(runtime("tracker"), TrackerSettings())
    bridge = ZenohBridge(runtime("gateway"), LiveState(), StreamHub())
    return [
        FuzzTarget(
            "detector:frame",
            "fleetsight/*/frame",
            cases.frame_samples(),
            detector.handle,
            cases.good_frame,
        ),
        FuzzTarget(
            "pose:detections",
            "fleetsight/*/detections",
            cases.json_samples("detections", cases.detection_sets(), limits.detections),
            pose.handle,
            lambda: cases.good_json("detections"),
        ),
        FuzzTarget(
            "pose:tracks",
            "fleetsight/*/tracks",
            cases.json_samples("tracks", cases.track_sets(), limits.tracks),
            pose.handle,
            lambda: cases.good_json("tracks"),
        ),
        FuzzTarget(
            "tracker:poses",
            "fleetsight/*/poses",
            cases.json_samples("poses", cases.pose_sets(), limits.poses),
            tracker.handle,
            lambda: cases.good_json("poses"),
        ),
        FuzzTarget(
            "gateway:tracks",
            "fleetsight/*/tracks",
            cases.json_samples("tracks", cases.track_sets(), limits.tracks),
            bridge.handle,
            lambda: cases.good_json("tracks"),
        ),
        FuzzTarget(
            "gateway:poses",
            "fleetsight/*/poses",
            cases.json_samples("poses", cases.pose_sets(), limits.poses),
            bridge.handle,
            lambda: cases.good_json("poses"),
        ),
        FuzzTarget(
            "gateway:status",
            "fleetsight/@status/*/*",
            cases.status_samples(),
            bridge.handle,
            cases.good_status,
        ),
    ]


def _run_cases(
    strategy: st.SearchStrategy[Any], examples: int, seed_value: int, case: Callable[[Any], None]
) -> None:
    """Call ``case`` on ``examples`` drawn examples (generation only: a case never fails, so
    hypothesis neither shrinks nor stores anything)."""

    @seed(seed_value)
    @settings(
        max_examples=examples,
        database=None,
        deadline=None,
        phases=[Phase.generate],
        suppress_health_check=list(HealthCheck),
        verbosity=Verbosity.quiet,
    )
    @given(strategy)
    def run(example: Any) -> None:
        case(example)

    run()


def fuzz_target(
    target: FuzzTarget, examples: int, seed_value: int = 0, generation_only: bool = False
) -> KeyReport:
    """Feed ``examples`` cases to the target's handler; what became of them. generation_only:
    the same cases drawn and handed to no handler, the baseline of the RSS figures (hypothesis
    itself grows with the cases it has drawn)."""
    report = KeyReport(target.name, target.key)
    handler: Handler = (lambda _: None) if generation_only else target.handler
    outcomes: Counter[str] = Counter()
    started, report.rss_mb["before"] = time.monotonic(), round(rss_mb(), 1)

    def case(sample: InboundSample) -> None:
        report.cases += 1
        try:
            handler(sample)
            report.accepted += 1
        except MessageRejected as refusal:
            outcomes[refusal.reason] += 1
        except Exception as error:  # noqa: BLE001 - a crash is what the fuzzer looks for
            _crash(report, f"{type(error).__name__}: {error}")

    _run_cases(target.cases, examples, seed_value, case)
    report.rejected_by_reason = dict(sorted(outcomes.items()))
    try:
        target.handler(target.good())
        report.good_accepted_after = True
    except Exception as error:  # noqa: BLE001 - reported, not raised
        _crash(report, f"valid message after the cases: {type(error).__name__}: {error}")
    report.seconds = round(time.monotonic() - started, 2)
    report.rss_mb["after"] = round(rss_mb(), 1)
    return report


def _crash(report: KeyReport, what: str) -> None:
    report.crashes += 1
    if len(report.crash_examples) < _MAX_CRASH_EXAMPLES:
        report.crash_examples.append(what[:300])


# -- the gateway's REST and WebSocket inputs ----------------------------------------------------

_PATHS = ("/v1/tracks", "/v1/poses", "/v1/cameras", "/v1/health", "/v1/tracks/7")
_PARAMETERS = ("camera", "id", "ids", "class", "frame", "quaternion", "units", "max_rate_hz")
_values = st.one_of(
    st.text(max_size=40),
    st.from_regex(r"\A[0-9,]{0,30}\Z"),
    st.sampled_from(["cam0", "enu", "ned", "unity", "wxyz", "mm", "NaN", "inf", "-1", "1e309"]),
    st.just("9" * 400),
    st.just(",".join(["7"] * 2000)),
)
_queries = st.dictionaries(st.sampled_from(_PARAMETERS) | st.text(max_size=10), _values, max_size=4)


class _GreetingHub(StreamHub):
    """A hub that offers each new stream client one empty set of the camera it asked for (any
    filter keeps it), so an accepted stream answers at once instead of waiting for the bridge."""

    def add(self, client: StreamClient) -> None:
        super().add(client)
        common = {"camera_id": client.filter.camera or cases.CAMERA, "seq": 1, "capture_ns": 1}
        if client.kind == "tracks":
            client.offer(Published(TrackSet(**common, tracker="fuzz", frame_id="world")))
        else:
            client.offer(Published(PoseSet(**common, solver="fuzz")))


def _client() -> Any:
    from fastapi.testclient import TestClient

    state = LiveState()
    state.put_tracks(TrackSet.model_validate_json(cases.good_json("tracks").payload))
    state.put_poses(PoseSet.model_validate_json(cases.good_json("poses").payload))
    app = create_app(FleetSightSettings(), state=state, hub=_GreetingHub())
    return TestClient(app)


def _segment(text: str) -> str:
    """Any text as one URL path segment (percent-encoded, as a client would send it)."""
    from urllib.parse import quote

    return quote(text, safe="")


def fuzz_rest(examples: int, seed_value: int = 0) -> KeyReport:
    """GET requests with hostile paths and query strings: refusals are 4xx with a JSON reason,
    never a 5xx."""
    report = KeyReport("gateway:rest", "GET /v1/...")
    outcomes: Counter[str] = Counter()
    started, report.rss_mb["before"] = time.monotonic(), round(rss_mb(), 1)
    paths = st.one_of(
        st.sampled_from(_PATHS), st.text(max_size=30).map(_segment).map("/v1/tracks/{}".format)
    )
    with _client() as client:

        def case(example: tuple[str, dict[str, str]]) -> None:
            path, query = example
            report.cases += 1
            try:
                response = client.get(path, params=query)
                body = response.json()
            except Exception as error:  # noqa: BLE001 - a crash is what the fuzzer looks for
                _crash(report, f"GET {path} {query}: {type(error).__name__}: {error}")
                return
            if response.status_code >= 500 or not isinstance(body, dict):
                _crash(report, f"GET {path} {query}: {response.status_code} {body!r}")
            elif response.status_code < 400:
                report.accepted += 1
            else:
                outcomes[f"http_{response.status_code}"] += 1

        _run_cases(st.tuples(paths, _queries), examples, seed_value, case)
        report.good_accepted_after = client.get("/v1/tracks").status_code == 200
    report.rejected_by_reason = dict(sorted(outcomes.items()))
    report.seconds = round(time.monotonic() - started, 2)
    report.rss_mb["after"] = round(rss_mb(), 1)
    return report


def fuzz_websocket(examples: int, seed_value: int = 0) -> KeyReport:
    """WebSocket streams opened with hostile query strings and sent hostile text: a bad parameter
    gets one error message and close code 1008, anything else a stream that keeps serving."""
    from starlette.websockets import WebSocketDisconnect

    report = KeyReport("gateway:ws", "WS /v1/stream/{tracks,poses}")
    outcomes: Counter[str] = Counter()
    started, report.rss_mb["before"] = time.monotonic(), round(rss_mb(), 1)
    texts = st.one_of(st.text(max_size=200), st.just("[" * 5000), st.just("x" * 100_000))
    with _client() as client:

        def case(example: tuple[str, dict[str, str], str]) -> None:
            kind, query, text = example
            report.cases += 1
            try:
                with client.websocket_connect(f"/v1/stream/{kind}", params=query) as socket:
                    socket.send_text(text)
                    first = socket.receive_json()
            except WebSocketDisconnect as closed:
                outcomes[f"closed_{closed.code}"] += 1
                return
            except Exception as error:  # noqa: BLE001 - a crash is what the fuzzer looks for
                _crash(report, f"WS {kind} {query}: {type(error).__name__}: {error}")
                return
            if first.get("type") == "error":
                outcomes[first.get("error", "error")] += 1
            elif first.get("type") == kind:
                report.accepted += 1
            else:
                _crash(report, f"WS {kind} {query}: unexpected first message {first!r}"[:300])

        kinds = st.sampled_from(["tracks", "poses"])
        _run_cases(st.tuples(kinds, _queries, texts), examples, seed_value, case)
        with client.websocket_connect("/v1/stream/tracks") as socket:
            report.good_accepted_after = socket.receive_json().get("type") == "tracks"
    report.rejected_by_reason = dict(sorted(outcomes.items()))
    report.seconds = round(time.monotonic() - started, 2)
    report.rss_mb["after"] = round(rss_mb(), 1)
    return report


# -- the command -------------------------------------------------------------------------------

TARGET_NAMES = (
    "detector:frame",
    "pose:detections",
    "pose:tracks",
    "tracker:poses",
    "gateway:tracks",
    "gateway:poses",
    "gateway:status",
    "gateway:rest",
    "gateway:ws",
)


def run_fuzz(
    examples: int, only: str | None = None, seed_value: int = 0, generation_only: bool = False
) -> list[KeyReport]:
    """Every target (or those whose name matches the regular expression ``only``); with
    generation_only, the service keys' cases are drawn and handed to no handler."""
    chosen = [n for n in TARGET_NAMES if only is None or re.search(only, n)]
    reports = []
    with isolated_session() as session:
        for target in service_targets(session):
            if target.name in chosen:
                reports.append(fuzz_target(target, examples, seed_value, generation_only))
    if generation_only:
        return reports
    if "gateway:rest" in chosen:
        reports.append(fuzz_rest(examples, seed_value))
    if "gateway:ws" in chosen:
        reports.append(fuzz_websocket(examples, seed_value))
    return reports


def bench_fuzz(
    examples: int,
    only: str | None,
    seed_value: int,
    json_path: Path | None,
    generation_only: bool = False,
) -> int:
    """Print a table, write the JSON; exit code 1 when any case crashed a handler."""
    from tabulate import tabulate

    reports = run_fuzz(examples, only, seed_value, generation_only)
    rows = [
        [
            r.name,
            r.cases,
            r.accepted,
            ", ".join(f"{k} {v}" for k, v in r.rejected_by_reason.items()),
            r.crashes,
            "yes" if r.good_accepted_after else "NO",
            f"{r.rss_mb['before']:.0f} → {r.rss_mb['after']:.0f}",
            f"{r.seconds:.1f}",
        ]
        for r in reports
    ]
    headers = [
        "key",
        "cases",
        "accepted",
        "rejected by reason",
        "crashes",
        "valid after",
        "RSS MiB",
        "s",
    ]
    print(tabulate(rows, headers=headers, tablefmt="github"))
    for report in reports:
        for example in report.crash_examples:
            print(f"crash in {report.name}: {example}")
    if json_path is not None:
        document = {
            "examples_per_key": examples,
            "seed": seed_value,
            "generation_only": generation_only,
            "keys": {report.name: asdict(report) for report in reports},
            "crashes": sum(r.crashes for r in reports),
        }
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(json.dumps(document, indent=2) + "\n")
    failed = any(r.crashes or not r.good_accepted_after for r in reports)
    return 1 if failed else 0
