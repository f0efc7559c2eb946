# `fleetsight eval tracking --config docs/tracker_pace.yaml`: DeepSORT in image space with the
# adaptive motion model of issue 13 (docs/tracker.md, "Pace"), every value chosen on the MOT17
# training half at speed-ups 1, 2 and 4. The same `tracker:` block goes under
# `tracker: {algorithm: ...}` in a deployment's configuration.
tracker:
  image:
    camera_motion_prior: true
    adaptive_noise:
      enabled: true
