# FleetSight under docker-compose: the official Zenoh router plus one container per service,
# all reading deploy/fleetsight.yaml; the environment points them at the router by name.
#   docker compose up --build        then open http://127.0.0.1:8000
x-fleetsight-service: &service
  build:
    context: .
    dockerfile: deploy/Dockerfile
  image: fleetsight:0.1.0
  restart: unless-stopped
  depends_on: [router]
  volumes:
    - ./deploy/fleetsight.yaml:/etc/fleetsight/fleetsight.yaml:ro
  environment: &environment
    FLEETSIGHT_ZENOH__CONNECT: '["tcp/router:7447"]'

services:
  router:
    image: eclipse/zenoh:1.10.2
    command: ["--config", "/etc/zenoh/router.json5"]
    volumes:
      - ./deploy/zenoh-router.json5:/etc/zenoh/router.json5:ro
    ports:
      - "127.0.0.1:7447:7447"

  camera:
    <<: *service
    command: ["run", "camera", "--camera", "cam0", "--config", "/etc/fleetsight/fleetsight.yaml"]

  detector:
    <<: *service
    command: ["run", "detector", "--instance", "detector", "--config", "/etc/fleetsight/fleetsight.yaml"]

  pose:
    <<: *service
    command: ["run", "pose", "--instance", "pose", "--config", "/etc/fleetsight/fleetsight.yaml"]

  tracker:
    <<: *service
    command: ["run", "tracker", "--instance", "tracker", "--config", "/etc/fleetsight/fleetsight.yaml"]

  gateway:
    <<: *service
    command: ["run", "gateway", "--instance", "gateway", "--config", "/etc/fleetsight/fleetsight.yaml"]
    environment:
      <<: *environment
      FLEETSIGHT_GATEWAY__HOST: 0.0.0.0
      # Every interface of the container, published on the host's loopback only (ports below);
      # set FLEETSIGHT_GATEWAY__READ_TOKENS before publishing it further (README: Gateway).
      FLEETSIGHT_GATEWAY__ALLOW_ANONYMOUS: "true"
    ports:
      - "127.0.0.1:8000:8000"
