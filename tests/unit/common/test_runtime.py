"""ServiceRuntime on real Zenoh sessions over loopback (router + clients in this process)."""

import json
import threading
import time

import pytest
import zenoh
from support import loopback_zenoh

from fleetsight.common.codec import decode_message, encode_message
from fleetsight.common.errors import MessageRejected, TransportError
from fleetsight.common.runtime import ServiceRuntime
from fleetsight.common.settings import ZenohSettings
from fleetsight.common.zenoh_session import open_session, zenoh_config
from fleetsight.proto import keys
from fleetsight.proto.messages import PoseSet, ServiceStatus

pytestmark = pytest.mark.timeout(60)


@pytest.fixture(scope="module")
def network():
    with loopback_zenoh(2) as clients:
        yield clients


def wait_until(predicate, timeout_s=5.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.02)
    return False


def test_config_has_explicit_endpoints_and_no_multicast():
    config = zenoh_config(
        ZenohSettings(connect=["tcp/127.0.0.1:1"], extra_config={"connect/timeout_ms": 500})
    )
    assert json.loads(config.get_json("scouting/multicast/enabled")) is False
    assert json.loads(config.get_json("connect/endpoints")) == ["tcp/127.0.0.1:1"]
    assert json.loads(config.get_json("mode")) == "client"


def test_unreachable_router_is_a_clear_error():
    with pytest.raises(
        TransportError, match=r"cannot open a Zenoh client session .*tcp/127\.0\.0\.1:1"
    ):
        open_session(ZenohSettings(connect=["tcp/127.0.0.1:1"]))
    with pytest.raises(TransportError, match="invalid Zenoh config entry"):
        zenoh_config(ZenohSettings(extra_config={"mode": "emperor"}))


def test_worker_counts_rejections_and_keeps_handling(network):
    service_session, test_session = network
    runtime = ServiceRuntime(service_session, "probe", "a", status_period_s=0.1)
    handled: list[int] = []

    def handler(sample):
        message = decode_message(sample.payload, PoseSet)
        if message.seq == 13:
            raise MessageRejected("unlucky", reason="superstition")
        if message.seq == 14:
            raise RuntimeError("bug")
        handled.append(message.seq)

    runtime.subscribe("fleetsight/*/poses")
    runtime.start()
    worker = threading.Thread(target=runtime.run_worker, args=(handler,), daemon=True)
    worker.start()
    statuses: list[ServiceStatus] = []
    status_subscriber = test_session.declare_subscriber(
        keys.status_key("probe", "a"),
        lambda s: statuses.append(ServiceStatus.model_validate_json(s.payload.to_bytes())),
    )
    time.sleep(0.3)
    for payload in [
        b"garbage",
        *(
            encode_message(PoseSet(camera_id="cam0", seq=i, capture_ns=i + 1, solver="s"))
            for i in (12, 13, 14, 15)
        ),
    ]:
        test_session.put("fleetsight/cam0/poses", payload)
        time.sleep(0.1)
    assert wait_until(lambda: handled == [12, 15])
    assert wait_until(
        lambda: statuses and statuses[-1].processed == 0 and statuses[-1].rejected == 2
    )
    last = statuses[-1]
    assert last.rejected_by_reason == {"not_json": 1, "superstition": 1} and last.errors == 1
    assert last.service == "probe" and last.camera_id == "*" and last.state == "running"
    runtime.close()
    worker.join(timeout=5)
    assert not worker.is_alive()
    assert wait_until(lambda: statuses[-1].state == "stopping")
    status_subscriber.undeclare()


def test_liveliness_token_lives_and_dies_with_the_runtime(network):
    service_session, test_session = network
    events: list[tuple[str, zenoh.SampleKind]] = []
    subscriber = test_session.liveliness().declare_subscriber(
        keys.ALL_ALIVE, lambda s: events.append((str(s.key_expr), s.kind)), history=True
    )
    runtime = ServiceRuntime(service_session, "probe", "b")
    runtime.start()
    assert wait_until(lambda: ("fleetsight/@alive/probe/b", zenoh.SampleKind.PUT) in events)
    runtime.close()
    assert wait_until(lambda: ("fleetsight/@alive/probe/b", zenoh.SampleKind.DELETE) in events)
    subscriber.undeclare()


def test_slow_worker_takes_the_newest_sample(network):
    service_session, test_session = network
    runtime = ServiceRuntime(service_session, "probe", "c")
    seen: list[int] = []
    gate = threading.Event()

    def slow(sample):
        gate.wait(5)
        seen.append(decode_message(sample.payload, PoseSet).seq)

    runtime.subscribe("fleetsight/slow/poses")
    runtime.start()
    worker = threading.Thread(target=runtime.run_worker, args=(slow,), daemon=True)
    worker.start()
    time.sleep(0.3)
    for seq in range(20):
        test_session.put(
            "fleetsight/slow/poses",
            encode_message(PoseSet(camera_id="slow", seq=seq, capture_ns=1, solver="s")),
        )
    time.sleep(0.5)
    gate.set()
    assert wait_until(lambda: seen and seen[-1] == 19)
    assert len(seen) <= 3 and runtime.dropped >= 17
    runtime.close()


def test_publishers_drop_rather_than_block(network):
    service_session, _ = network
    runtime = ServiceRuntime(service_session, "probe", "d")
    publisher = runtime.publisher("fleetsight/cam0/tracks")
    assert publisher.congestion_control == zenoh.CongestionControl.DROP
    assert runtime.publisher("fleetsight/cam0/tracks") is publisher
    runtime.close()


def test_a_handler_hung_on_one_input_makes_the_status_say_stalled(network):
    service_session, test_session = network
    runtime = ServiceRuntime(service_session, "probe", "e", stall_after_s=0.4)
    gate = threading.Event()
    handled: list[int] = []

    def hangs(sample):
        gate.wait(5)
        handled.append(1)

    runtime.subscribe("fleetsight/hung/poses")
    runtime.start()
    worker = threading.Thread(target=runtime.run_worker, args=(hangs,), daemon=True)
    worker.start()
    assert runtime.status().state == "running"  # idle, no input: not stalled
    time.sleep(0.3)
    test_session.put(
        "fleetsight/hung/poses",
        encode_message(PoseSet(camera_id="hung", seq=1, capture_ns=1, solver="s")),
    )
    assert wait_until(lambda: runtime.status().state == "degraded")
    status = runtime.status()
    assert status.detail.startswith("stalled: one input in hand for"), status.detail
    assert runtime.state == "running"  # the service's own state is left alone
    gate.set()
    assert wait_until(lambda: handled == [1])
    assert runtime.status().state == "running" and runtime.status().detail == ""
    runtime.close()
