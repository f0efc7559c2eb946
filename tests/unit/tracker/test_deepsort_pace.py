"""The pace meter (issue 13): a camera's recent planar surprises switch the adaptive noise."""

import numpy as np

from fleetsight.tracker.deepsort.pace import PaceMeter
from fleetsight.tracker.deepsort.settings import AdaptiveNoiseSettings


def meter(**settings) -> PaceMeter:
    return PaceMeter(AdaptiveNoiseSettings(activation="measured_pace", pace_window=10, **settings))


def test_always_is_on_from_the_start_and_stays_on():
    always = PaceMeter(AdaptiveNoiseSettings(activation="always"))
    assert always.active
    always.add(np.zeros(1000))
    assert always.active


def test_it_stays_off_until_the_window_is_full_and_its_median_reaches_the_threshold():
    pace = meter(pace_on_median=0.5)
    pace.add(np.full(9, 5.0))  # surprising, but only 9 of 10 matches seen
    assert not pace.active
    pace.add(np.array([5.0]))
    assert pace.active
    calm = meter(pace_on_median=0.5)
    calm.add(np.full(50, 0.3))  # MOT17 at its own pace: a cautious filter, median < 0.5
    assert not calm.active
    calm.add(np.full(4, 2.0))  # a few surprises do not move the median
    assert not calm.active
    calm.add(np.full(6, 2.0))  # most of the window does
    assert calm.active


def test_it_turns_off_below_the_off_threshold_and_zero_keeps_it_on():
    pace = meter(pace_on_median=0.5, pace_off_median=0.35)
    pace.add(np.full(10, 1.0))
    pace.add(np.full(10, 0.4))  # between the thresholds: stays on
    assert pace.active
    pace.add(np.full(10, 0.2))
    assert not pace.active
    latched = meter(pace_on_median=0.5, pace_off_median=0.0)
    latched.add(np.full(10, 1.0))
    latched.add(np.full(100, 0.0))
    assert latched.active


def test_a_frame_larger_than_the_window_keeps_its_latest_values():
    pace = meter(pace_on_median=0.5)
    pace.add(np.concatenate([np.full(10, 5.0), np.full(10, 0.1)]))
    assert not pace.active
