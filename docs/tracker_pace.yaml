# `fleetsight eval tracking --config docs/tracker_pace.yaml`: DeepSORT with the adaptive motion
# model of issue 13 (docs/tracker.md, "Pace"), chosen on the MOT17 training half at speed-ups 1, 2
# and 4 (gaps 1 and 10). Image space: the adaptive noise switched on by the camera's measured pace
# (deepsort/pace.py: the median planar surprise of the last 100 matches reaches 0.5, then stays
# on), the camera-motion prior with it, a sustained (piecewise-constant) acceleration noise of
# 0.5 box heights / s^2, and the first frame's tracks confirmed at once. World space: the adaptive
# noise always on, chosen on arena tuning seed 1. The same `tracker:` block goes under
# `tracker: {algorithm: ...}` in a deployment's configuration.
tracker:
  image:
    camera_motion_prior: true
    sustained_acceleration_std_per_height: 0.5
    confirm_first_frame: true
    adaptive_noise:
      enabled: true
      activation: measured_pace
      pace_window: 100
      pace_on_median: 0.5
      pace_off_median: 0
  world:
    adaptive_noise:
      enabled: true
      manoeuvre_needs_persistence: false
