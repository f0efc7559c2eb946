"""Fuzzing (hypothesis, bounded): every subscribed key's real handler and the gateway's REST and
WebSocket inputs fed hostile data (services/bench/fuzz_cases.py) never crash and keep serving;
one smoke test sends such data over real Zenoh on loopback. `fleetsight bench fuzz` runs 10,000
cases per key."""

import threading
import time

import pytest
import zenoh
from support import loopback_zenoh

from fleetsight.bench import fuzz
from fleetsight.bench import fuzz_cases as cases
from fleetsight.common.runtime import ServiceRuntime
from fleetsight.gateway.bridge import ZenohBridge
from fleetsight.gateway.state import LiveState
from fleetsight.gateway.streams import StreamHub
from fleetsight.proto import keys

pytestmark = pytest.mark.timeout(120)
EXAMPLES = 40

# Every reason a stage gives for refusing a whole message; anything else is a new failure mode.
KNOWN_REASONS = {
    "too_large",
    "not_json",
    "wrong_schema",
    "non_finite",
    "invalid_message",
    "undecodable_frame",
    "frame_too_large",
    "key_mismatch",
    "future_time",
    "too_many_cameras",
    "duplicate",
    "out_of_order",
    "time_backwards",
    "calibration_size",
}


@pytest.fixture(scope="module")
def targets():
    with fuzz.isolated_session() as session:
        yield {target.name: target for target in fuzz.service_targets(session)}


@pytest.mark.parametrize(
    "name",
    [
        "detector:frame",
        "pose:detections",
        "pose:tracks",
        "tracker:poses",
        "gateway:tracks",
        "gateway:poses",
        "gateway:status",
    ],
)
def test_hostile_samples_never_crash_a_handler(targets, name):
    report = fuzz.fuzz_target(targets[name], EXAMPLES, seed_value=1)
    assert report.crashes == 0, report.crash_examples
    assert report.cases == EXAMPLES and report.good_accepted_after
    assert set(report.rejected_by_reason) <= KNOWN_REASONS
    # The cases reach past the first check: refusals for several reasons.
    assert len(report.rejected_by_reason) >= 3


def test_hostile_requests_never_crash_the_gateway():
    rest = fuzz.fuzz_rest(EXAMPLES, seed_value=1)
    assert rest.crashes == 0, rest.crash_examples
    assert rest.good_accepted_after and set(rest.rejected_by_reason) <= {
        "http_400",
        "http_404",
        "http_422",
    }
    streams = fuzz.fuzz_websocket(EXAMPLES // 2, seed_value=1)
    assert streams.crashes == 0, streams.crash_examples
    assert streams.good_accepted_after and streams.cases == EXAMPLES // 2


def test_hostile_samples_over_zenoh_are_counted_and_the_gateway_keeps_serving():
    drawn: list = []
    fuzz._run_cases(
        cases.json_samples("tracks", cases.track_sets(), 4 * 2**20), 30, 2, drawn.append
    )
    with loopback_zenoh(2) as (gateway_session, test_session):
        runtime = ServiceRuntime(gateway_session, "gateway", "fuzz")
        state = LiveState()
        bridge = ZenohBridge(runtime, state, StreamHub())
        runtime.subscribe(keys.all_cameras("tracks"))
        worker = threading.Thread(target=runtime.run_worker, args=(bridge.handle,))
        worker.start()
        try:
            time.sleep(0.3)
            # BLOCK: Zenoh's default for a put drops a sample under congestion (a 4 MiB one, say),
            # and the count below needs every sample delivered.
            block = zenoh.CongestionControl.BLOCK
            for sample in drawn:
                test_session.put(sample.key, sample.payload, congestion_control=block)
                time.sleep(0.01)
            good = cases.good_json("tracks")
            test_session.put(good.key, good.payload, congestion_control=block)
            deadline = time.monotonic() + 10
            while time.monotonic() < deadline:
                status = runtime.status()
                seen = status.processed + status.rejected + status.dropped + status.errors
                if seen == len(drawn) + 1 and "cam0" in state.tracks():
                    break
                time.sleep(0.05)
            status = runtime.status()
            assert status.errors == 0
            assert status.processed + status.rejected + status.dropped == len(drawn) + 1
            assert state.tracks()["cam0"].tracker == "good"
            assert set(status.rejected_by_reason) <= KNOWN_REASONS
        finally:
            runtime.close()
            worker.join(timeout=5)
