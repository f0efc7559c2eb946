# fleetsight-coppeliasim --config clients/coppeliasim/bridge.example.yaml
source: gateway         # or zenoh: straight from the bus (pip install './clients/coppeliasim[zenoh]')
gateway:
  url: http://127.0.0.1:8000
  # token: ...          # where the gateway requires bearer tokens
  # camera: cam0        # only this camera's tracks
  max_rate_hz: 30
zenoh:                  # used with source: zenoh
  connect: [tcp/127.0.0.1:7447]   # the FleetSight router
  # camera: cam0        # only this camera's tracks (fleetsight/cam0/tracks)
coppeliasim:
  host: 127.0.0.1
  port: 23000           # the ZMQ Remote API add-on's default
  stepping: false       # true: one sim.step() after each TrackSet
  start_simulation: false
  timeout_s: 5.0         # no answer within this: stop with an error
world:                  # FleetSight's world origin in the scene (identity: same frame)
  parent: null
  position_m: [0.0, 0.0, 0.0]
  rotation_xyzw: [0.0, 0.0, 0.0, 1.0]
states: [confirmed]
mappings:
  - track_id: 1         # this robot moves this object
    objects: [/Robot1]
  - class_name: rover   # rover tracks take these objects in order of appearance
    objects: [/RoverA, /RoverB]
    body_rotation_xyzw: [0.0, 0.0, 0.7071068, 0.7071068]  # model's forward is its +y
