import pytest

from fleetsight.proto import keys


def test_data_keys_round_trip():
    key = keys.data_key("cam0", "tracks")
    assert key == "fleetsight/cam0/tracks"
    assert keys.parse_data_key(key) == ("cam0", "tracks")
    assert keys.all_cameras("frame") == "fleetsight/*/frame"


@pytest.mark.parametrize(
    "key",
    [
        "fleetsight/cam0/unknown",
        "other/cam0/tracks",
        "fleetsight/a/b/tracks",
        "fleetsight/@status/tracks",
    ],
)
def test_non_data_keys_are_refused(key):
    with pytest.raises(ValueError):
        keys.parse_data_key(key)


def test_service_keys():
    assert keys.alive_key("detector", "host-1") == "fleetsight/@alive/detector/host-1"
    assert keys.parse_service_key(keys.status_key("pose", "p")) == ("pose", "p")
    with pytest.raises(ValueError):
        keys.alive_key("detector", "a/b")
    with pytest.raises(ValueError):
        keys.data_key("cam/0", "frame")
