"""Clock offsets over real Zenoh sessions on loopback (fleetsight.common.clock)."""

import time

from support import loopback_zenoh

from fleetsight.common.clock import measure_offsets, serve_clock


def test_same_host_offset_is_near_zero_and_a_skewed_clock_is_measured():
    with loopback_zenoh(clients=3) as (here, there, skewed):
        serve_clock(there, "pose", "p1")
        serve_clock(skewed, "camera", "cam0", clock=lambda: time.time_ns() + 2_500_000_000)
        time.sleep(0.3)
        offsets = {o.instance: o for o in measure_offsets(here, pings=4)}
    assert set(offsets) == {"p1", "cam0"}
    for offset in offsets.values():
        assert 0 <= offset.rtt_ms < 500
    assert abs(offsets["p1"].offset_ms) <= offsets["p1"].rtt_ms / 2 + 1
    assert abs(offsets["cam0"].offset_ms - 2500) <= offsets["cam0"].rtt_ms / 2 + 1


def test_nobody_answering_gives_no_offsets():
    with loopback_zenoh(clients=1) as (here,):
        assert measure_offsets(here, pings=1, timeout_s=0.3) == []
