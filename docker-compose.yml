# FleetSight under docker-compose: the official Zenoh router plus one container per service, in
# Zenoh client mode, all reading deploy/fleetsight.yaml (the file `fleetsight up --config` runs).
#   docker compose up --build             then open http://127.0.0.1:8000
#   docker compose --profile gpu up --build --scale detector=0   the detector on an NVIDIA GPU
# Images: deploy/slim.Dockerfile (gateway: no torch, no OpenCV) and deploy/perception.Dockerfile.
# Only loopback ports are published; README, "Secure deployment" before opening them wider.
name: fleetsight

x-config: &config
  - ./deploy/fleetsight.yaml:/etc/fleetsight/fleetsight.yaml:ro
  - ./deploy/calibration:/etc/fleetsight/calibration:ro

x-environment: &environment
  FLEETSIGHT_ZENOH__MODE: client
  FLEETSIGHT_ZENOH__CONNECT: '["tcp/router:7447"]'

x-healthcheck: &healthcheck
  test: ["CMD", "fleetsight", "healthcheck", "--timeout-s", "5"]
  interval: 15s
  timeout: 10s
  retries: 3
  start_period: 120s

x-perception: &perception
  build:
    context: .
    dockerfile: deploy/perception.Dockerfile
  image: fleetsight-perception:0.1.0
  restart: unless-stopped
  depends_on: [router]
  volumes:
    - ./deploy/fleetsight.yaml:/etc/fleetsight/fleetsight.yaml:ro
    - ./deploy/calibration:/etc/fleetsight/calibration:ro
    - fleetsight-data:/var/lib/fleetsight
  environment: *environment
  healthcheck: *healthcheck

services:
  router:
    image: eclipse/zenoh:1.10.2
    restart: unless-stopped
    command: ["--config", "/etc/zenoh/router.json5"]
    volumes:
      - ./deploy/zenoh-router.json5:/etc/zenoh/router.json5:ro
    ports:
      - "127.0.0.1:7447:7447"

  camera:
    <<: *perception
    command: ["run", "camera", "--camera", "cam0", "--config", "/etc/fleetsight/fleetsight.yaml"]

  detector:
    <<: *perception
    command: ["run", "detector", "--instance", "detector", "--config", "/etc/fleetsight/fleetsight.yaml"]

  detector-gpu:
    <<: *perception
    profiles: [gpu]
    build:
      context: .
      dockerfile: deploy/perception.Dockerfile
      args:   # torch's CUDA wheels bring the CUDA runtime: the host needs the driver only
        TORCH_INDEX: https://download.pytorch.org/whl/cu128
    image: fleetsight-perception:0.1.0-cuda
    command: ["run", "detector", "--instance", "detector-gpu", "--config", "/etc/fleetsight/fleetsight.yaml"]
    environment:
      <<: *environment
      FLEETSIGHT_DETECTOR__MODEL__DEVICE: cuda
    deploy:
      resources:
        reservations:
          devices:
            - driver: nvidia
              count: 1
              capabilities: [gpu]

  pose:
    <<: *perception
    command: ["run", "pose", "--instance", "pose", "--config", "/etc/fleetsight/fleetsight.yaml"]

  tracker:
    <<: *perception
    command: ["run", "tracker", "--instance", "tracker", "--config", "/etc/fleetsight/fleetsight.yaml"]

  gateway:
    build:
      context: .
      dockerfile: deploy/slim.Dockerfile
    image: fleetsight-slim:0.1.0
    restart: unless-stopped
    depends_on: [router]
    command: ["run", "gateway", "--instance", "gateway", "--config", "/etc/fleetsight/fleetsight.yaml"]
    volumes: *config
    environment:
      <<: *environment
      FLEETSIGHT_GATEWAY__HOST: 0.0.0.0
      # Every interface of the container, published on the host's loopback only (ports below);
      # set FLEETSIGHT_GATEWAY__READ_TOKENS before publishing it further (README: Gateway).
      FLEETSIGHT_GATEWAY__ALLOW_ANONYMOUS: "true"
    healthcheck:
      <<: *healthcheck
      start_period: 30s
    ports:
      - "127.0.0.1:8000:8000"

volumes:
  fleetsight-data: {}   # models (/var/lib/fleetsight/models) and recordings
