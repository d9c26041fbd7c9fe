# The longline SITL stack: a Zenoh router, the plant (vehicle + autopilot), the companion,
# and an optional telemetry monitor (profile "monitor").
#
#   docker compose -f docker/compose.yaml up --build            # upstream images (a registry)
#   docker compose -f docker/compose.yaml --env-file docker/local.env up   # local images only
#
# Profile "ardupilot" (ArduCopter SITL instead of longline's plant): see the arducopter service.
#
# Configuration by environment (defaults below): VEHICLE, LOAD_MASS_KG, PLANT_CLOCK, RT_PRIORITY
# (SCHED_FIFO priority of the plant's and the companion's loops, default 0: off; SYS_NICE is
# granted, but Docker also needs a real-time budget for the container, `dockerd --cpu-rt-runtime`,
# where the kernel has RT group scheduling: without it the loops warn and run at normal priority),
# GCS_HOST (where QGroundControl listens on udp 14550), ROUTER_IMAGE / ROUTER_COMMAND
# (eclipse/zenoh by default; docker/local.env selects `longline router`), LONGLINE_IMAGE,
# LONGLINE_BASE, ZENOH_SECURITY (default ./zenoh). Missions are mounted from
# ../mission/examples at /missions.
#
# Zenoh is secured by default (docs/security.md, "Zenoh access control"): the router loads
# zenoh/router.json5 (user/password authentication, access rules by role), the companion
# authenticates as `vehicle`, the health check and the monitor as `observer`; commands from
# outside need the operator's credentials:
#   longline cmd start --vehicle vehicle1 --zenoh tcp/HOST:7447 --zenoh-credentials docker/zenoh/operator.cred
# The files in zenoh/ are EXAMPLES with public passwords: issue your own (longline
# zenoh-credentials) into another folder and set ZENOH_SECURITY to it, or replace them. They
# must be mode 600 (a git checkout makes them 644): chmod 600 docker/zenoh/users.txt docker/zenoh/*.cred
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
    # zenohd (the upstream image) takes the same config; it resolves the relative dictionary
    # path against its working directory, hence working_dir
    command: ${ROUTER_COMMAND:--c /etc/longline/zenoh/router.json5}
    working_dir: /etc/longline/zenoh
    volumes:
      - ${ZENOH_SECURITY:-./zenoh}/router.json5:/etc/longline/zenoh/router.json5:ro
      - ${ZENOH_SECURITY:-./zenoh}/users.txt:/etc/longline/zenoh/users.txt:ro
    ports:
      - "7447:7447/tcp"        # Zenoh clients outside (longline mission upload --zenoh tcp/HOST:7447)
    stop_grace_period: 5s

  plant:
    <<: *longline
    command: >-
      plant --mavlink udpin://0.0.0.0:14540
      --mavlink udpout://${GCS_HOST:-host.docker.internal}:14550
      --clock ${PLANT_CLOCK:-realtime} --load-mass-kg ${LOAD_MASS_KG:-0.085}
      --tlog /data/plant.tlog --stats /data/plant-stats.json --rt-priority ${RT_PRIORITY:-0}
    cap_add: [SYS_NICE]        # --rt-priority: the physics loop under SCHED_FIFO (docs/performance.md)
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
      --zenoh tcp/router:7447 --zenoh-credentials /etc/longline/zenoh/vehicle.cred --out /data/flight
      --rt-priority ${RT_PRIORITY:-0}
    cap_add: [SYS_NICE]        # RT_PRIORITY > 0: the control loop under SCHED_FIFO; refused, it warns and runs on
    volumes:
      - logs:/data
      - ../mission/examples:/missions:ro
      - ${ZENOH_SECURITY:-./zenoh}/vehicle.cred:/etc/longline/zenoh/vehicle.cred:ro
      - ${ZENOH_SECURITY:-./zenoh}/observer.cred:/etc/longline/zenoh/observer.cred:ro
    depends_on:
      plant:
        condition: service_healthy
      router:
        condition: service_started
    healthcheck:
      # `cmd status` is read-only (telemetry/status): the observer's credentials are enough
      test: ["CMD-SHELL", "longline cmd status --vehicle $$VEHICLE --zenoh tcp/router:7447 --zenoh-credentials /etc/longline/zenoh/observer.cred --timeout-s 3"]
      interval: 5s
      timeout: 15s
      retries: 12
    stop_grace_period: 30s     # on SIGTERM in flight the companion holds, lands, then exits

  # --- profile "ardupilot": ArduCopter SITL (its own physics, EKF, slung payload) instead of
  # longline's plant, from a mounted binary (read-only; ARDUPILOT_DIR, default the shared one
  # beside the repo). Name the services so that the longline plant/companion stay down:
  #   docker-compose -f docker/compose.yaml --profile ardupilot up -d router arducopter companion-ardupilot
  # The companion flies mission/examples/ardupilot-slung-payload.yaml at once (--start) and
  # writes /data/flight-ardupilot; docs/ardupilot.md. The image needs glibc/libstdc++ only.
  arducopter:
    <<: *longline
    profiles: ["ardupilot"]
    entrypoint: ["/bin/sh", "-c"]
    command:
      - >-
        mkdir -p /tmp/ap && cd /tmp/ap && cp /ardupilot/copter.parm /ardupilot/slung-payload.parm . &&
        exec /ardupilot/arducopter --model + --speedup ${AP_SPEEDUP:-1} -I0 -w
        --defaults copter.parm,slung-payload.parm --home -35.363261,149.165230,584,353
    volumes:
      - ${ARDUPILOT_DIR:-../../shared/autopilots/ardupilot}:/ardupilot:ro
    expose:
      - "5760"
    stop_grace_period: 5s

  companion-ardupilot:
    <<: *longline
    profiles: ["ardupilot"]
    command: >-
      companion --autopilot ardupilot --mavlink tcp:arducopter:5760 --load-source payload
      --vehicle ${VEHICLE:-vehicle1} --mission /missions/ardupilot-slung-payload.yaml --start --exit-when-done
      --zenoh tcp/router:7447 --zenoh-credentials /etc/longline/zenoh/vehicle.cred --out /data/flight-ardupilot
    volumes:
      - logs:/data
      - ../mission/examples:/missions:ro
      - ${ZENOH_SECURITY:-./zenoh}/vehicle.cred:/etc/longline/zenoh/vehicle.cred:ro
    depends_on:
      - arducopter
      - router
    stop_grace_period: 30s

  monitor:
    <<: *longline
    profiles: ["monitor"]
    command: >-
      monitor --vehicle ${VEHICLE:-vehicle1} --zenoh tcp/router:7447
      --zenoh-credentials /etc/longline/zenoh/observer.cred --record /data/telemetry.csv --timeout-s 300
    volumes:
      - logs:/data
      - ${ZENOH_SECURITY:-./zenoh}/observer.cred:/etc/longline/zenoh/observer.cred:ro
    depends_on:
      - companion
    tty: true

volumes:
  logs:
