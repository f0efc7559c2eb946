"""Adapted DeepSORT (YolPnP-FT, Algorithm 2): Kalman filter, Mahalanobis/cosine cascade, proximity
stage.

The package imports nothing itself, so that reading its settings (settings.py, a leaf the system
config imports) does not load the tracker: import from the modules, tracker.py (DeepSortTracker,
TrackerState, StepResult), observation.py (Observation, build_observations), bookkeeping.py
(FrameClock, TrackIdAllocator, ...) and settings.py (DeepSortSettings).
"""
