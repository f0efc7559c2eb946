import threading
import time

import pytest

from fleetsight.common.channel import ChannelClosed, LatestChannel


def test_newest_item_per_key_wins_and_drops_are_counted():
    channel = LatestChannel()
    for i in range(5):
        channel.put("cam0", i)
    assert channel.get(timeout=0) == ("cam0", 4)
    assert channel.dropped == 4 and channel.received == 5
    assert channel.get(timeout=0) is None


def test_keys_are_served_in_arrival_order():
    channel = LatestChannel()
    channel.put("a", 1)
    channel.put("b", 1)
    channel.put("a", 2)  # replaces a's item but keeps a's place
    assert [channel.get(0), channel.get(0)] == [("a", 2), ("b", 1)]


def test_capacity_bounds_the_number_of_keys():
    channel = LatestChannel(max_keys=2)
    for key in "abc":
        channel.put(key, key)
    assert len(channel) == 2 and channel.dropped == 1
    assert channel.get(0) == ("b", "b")


def test_get_waits_for_a_put():
    channel = LatestChannel()
    threading.Timer(0.05, channel.put, args=("k", 1)).start()
    started = time.monotonic()
    assert channel.get(timeout=2) == ("k", 1)
    assert time.monotonic() - started < 1


def test_close_wakes_a_waiting_get():
    channel = LatestChannel()
    threading.Timer(0.05, channel.close).start()
    with pytest.raises(ChannelClosed):
        channel.get(timeout=5)
    assert channel.put("k", 1) is False


def test_put_never_blocks_under_load():
    channel = LatestChannel()
    started = time.perf_counter()
    for i in range(100_000):
        channel.put(f"k{i % 4}", i)
    assert time.perf_counter() - started < 2
    assert len(channel) == 4
