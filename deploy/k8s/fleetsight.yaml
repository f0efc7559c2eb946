# FleetSight system config: one file for every service (`fleetsight up --config`, `fleetsight run
# <service> --config`, and every container in docker-compose.yml). Every key has a default: this
# file spells out the ones a lab changes first. Unknown keys are errors. Any value can be
# overridden by an environment variable: FLEETSIGHT_<SECTION>__<KEY>, e.g. FLEETSIGHT_GATEWAY__PORT.

# profile: fast             # named defaults under this file's keys: accurate (the defaults: the
                            # detector on torch) or fast (the same weights under ONNX Runtime, half
                            # the detector's CPU per frame); `fleetsight up --profile fast` too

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
      type: sim             # the simulated arena (the demo's lab); video, images, device, realsense for real cameras
      arena:                # merged over the demo arena: 5 look-alike robots in formation, seen from 2 m at 15 fps
        seed: 0
    # A sim camera brings its own exact calibration. A real one (video, images, device,
    # realsense) is refused without `calibration:` here: the path of the file `fleetsight
    # calibrate` writes (or its content inline), e.g.
    #   source: {type: device, device: 0, width: 1280, height: 720}
    #   calibration: cam0.json
    # (`fleetsight calibrate board`, `... intrinsics`, `... world`: README, Real camera quick start).

detector:
  model:
    type: network           # the keypoint network + refiner trained here; colour_blob for the synthetic box robots
    backend: torch          # torch, onnx (our export) or ultralytics_onnx (a YOLOv8/YOLO11 pose model)
    threads: 1

pose:
  solver:
    type: pnp_ft            # PnP-FT on the 22 registry keypoints; planar for the synthetic box robots

tracker:
  algorithm:
    type: deepsort          # DeepSORT on the world floor plane (poses in, metres)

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
