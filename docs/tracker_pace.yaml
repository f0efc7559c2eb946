# `fleetsight eval tracking --config docs/tracker_pace.yaml`: DeepSORT with the adaptive motion
# model of issue 13 (docs/tracker.md, "Pace"); image-space values chosen on the MOT17 training half
# at speed-ups 1, 2 and 4, world-space ones on arena tuning seed 1. The same `tracker:` block goes
# under `tracker: {algorithm: ...}` in a deployment's configuration.
tracker:
  image:
    camera_motion_prior: true
    adaptive_noise:
      enabled: true
  world:
    adaptive_noise:
      enabled: true
      manoeuvre_needs_persistence: false
