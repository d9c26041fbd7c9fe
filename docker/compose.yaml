# The longline SITL stack: a Zenoh router, the plant (vehicle + autopilot), the companion,
# and an optional telemetry monitor (profile "monitor").
#
#   docker compose -f docker/compose.yaml up --build            # upstream images (a registry)
#   docker compose -f docker/compose.yaml --env-file docker/local.env up   # local images only
#
# Configuration by environment (defaults below): VEHICLE, LOAD_MASS_KG, PLANT_CLOCK,
# GCS_HOST (where QGroundControl listens on udp 14550), ROUTER_IMAGE / ROUTER_COMMAND
# (eclipse/zenoh by default; docker/local.env selects `longline router`), LONGLINE_IMAGE,
# LONGLINE_BASE. Missions are mounted from ../mission/examples at /missions.
version: "3.8"

x-longline: &longline
  image: ${LONGLINE_IMAGE:-longline:latest}
  build:
    context: ..
    dockerfile: docker/Dockerfile
    args:
      BASE: ${LONGLINE_BASE:-python:3.11-slim}
  volumes:
    - logs:/data
    - ../mission/examples:/missions:ro
  environment:
    VEHICLE: ${VEHICLE:-vehicle1}
  stop_signal: SIGTERM
  restart: "no"

services:
  router:
    image: ${ROUTER_IMAGE:-eclipse/zenoh:1.10.2}
    command: ${ROUTER_COMMAND:-}
    ports:
      - "7447:7447/tcp"        # Zenoh clients outside (longline mission upload --zenoh tcp/HOST:7447)
    stop_grace_period: 5s

  plant:
    <<: *longline
    command: >-
      plant --mavlink udpin://0.0.0.0:14540
      --mavlink udpout://${GCS_HOST:-host.docker.internal}:14550
      --clock ${PLANT_CLOCK:-realtime} --load-mass-kg ${LOAD_MASS_KG:-0.085}
      --tlog /data/plant.tlog --stats /data/plant-stats.json
    extra_hosts:
      - "host.docker.internal:host-gateway"
    ports:
      - "14540:14540/udp"      # the companion link (a companion outside the stack may use it)
    healthcheck:
      test: ["CMD", "longline", "ping", "--mavlink", "udpout://127.0.0.1:14540", "--timeout-s", "3"]
      interval: 5s
      timeout: 10s
      retries: 12
    stop_grace_period: 10s

  companion:
    <<: *longline
    command: >-
      companion --mavlink udpout://plant:14540 --vehicle ${VEHICLE:-vehicle1}
      --zenoh tcp/router:7447 --out /data/flight
    depends_on:
      plant:
        condition: service_healthy
      router:
        condition: service_started
    healthcheck:
      test: ["CMD-SHELL", "longline cmd status --vehicle $$VEHICLE --zenoh tcp/router:7447 --timeout-s 3"]
      interval: 5s
      timeout: 15s
      retries: 12
    stop_grace_period: 30s     # on SIGTERM in flight the companion holds, lands, then exits

  monitor:
    <<: *longline
    profiles: ["monitor"]
    command: >-
      monitor --vehicle ${VEHICLE:-vehicle1} --zenoh tcp/router:7447 --record /data/telemetry.csv
    depends_on:
      - companion
    tty: true

volumes:
  logs:
