# FleetSight system config: one file for every service (`fleetsight up --config`, `fleetsight run
# <service> --config`, and every container in docker-compose.yml). Every key has a default: this
# file spells out the ones a lab changes first. Unknown keys are errors. Any value can be
# overridden by an environment variable: FLEETSIGHT_<SECTION>__<KEY>, e.g. FLEETSIGHT_GATEWAY__PORT.

zenoh:                      # how each service joins the Zenoh network
  mode: client
  connect: ["tcp/127.0.0.1:7447"]
  multicast_scouting: false

router:                     # the router `fleetsight up` starts (docker-compose runs the official image)
  enabled: true
  listen: ["tcp/127.0.0.1:7447"]

cameras:
  - id: cam0
    encoding: bgr8          # raw pixels on one host; jpeg between hosts
    source:
      type: synthetic       # the foundation's synthetic arena: box robots driving a circle
      robots: 5
      fps: 30
      seed: 0
    calibration:            # RealSense D435i-like colour stream, 2 m above the floor, looking down
      width: 640
      height: 480
      fx: 615.0
      fy: 615.0
      cx: 320.0
      cy: 240.0
      distortion: [0.0, 0.0, 0.0, 0.0, 0.0]
      position_m: [0.0, 0.0, 2.0]
      rotation_xyzw: [1.0, 0.0, 0.0, 0.0]

gateway:
  host: 127.0.0.1
  port: 8000

supervisor:
  services: [camera, detector, pose, tracker, gateway]
  restart:
    max_restarts: 5
    window_s: 60
    backoff_initial_s: 0.5
    backoff_max_s: 10
