"""The simulated arena as a real camera process: frames and ground truth on Zenoh; the
perception services never subscribe to the ground truth."""

import time

import pytest

from fleetsight.common.settings import ZenohSettings
from fleetsight.common.zenoh_session import open_session
from fleetsight.proto.messages import GroundTruthSet

pytestmark = pytest.mark.timeout(120)


def test_truth_is_published_and_no_perception_service_subscribes(system_factory):
    system = system_factory(
        cameras=[{"id": "cam0", "source": {"type": "sim", "arena": {"seed": 3}}}]
    )
    system.wait_for(
        lambda: {"camera", "detector", "pose", "tracker", "gateway"} <= set(system.health_pids()),
        60,
        "every service up",
    )
    observer = open_session(ZenohSettings(connect=[system.router_endpoint]))
    try:
        probe = observer.declare_publisher("fleetsight/cam0/groundtruth")
        time.sleep(1.0)
        assert not probe.matching_status.matching, (
            "a running service subscribes to the ground truth"
        )

        received: list[GroundTruthSet] = []
        control = open_session(ZenohSettings(connect=[system.router_endpoint]))
        subscriber = control.declare_subscriber(
            "fleetsight/cam0/groundtruth",
            lambda sample: received.append(
                GroundTruthSet.model_validate_json(sample.payload.to_bytes())
            ),
        )
        deadline = time.monotonic() + 10
        while (
            len(received) < 3 or not probe.matching_status.matching
        ) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert probe.matching_status.matching, "the matching check cannot see subscribers"
        assert len(received) >= 3 and len(received[-1].robots) == 5
        assert received[-1].seq > received[0].seq
        subscriber.undeclare()
        control.close()
        probe.undeclare()
    finally:
        observer.close()
