# hexftc SITL stack: one container per process, the mission's exit code is the verdict.
#
#   mkdir -p runs/compose
#   docker compose -f docker/docker-compose.yml up --build \
#       --abort-on-container-exit --exit-code-from mission        # Compose v2
#   docker-compose -f docker/docker-compose.yml ...                # Compose 1.29 (Debian's)
#
# The file is written for both: no top-level `name:` (1.29 rejects it; the project name
# "hexftc" comes from docker/.env), the Compose Specification's keys otherwise. Without an
# image registry, build the base image from Debian's packages and the wheels on the host first,
# then point the build at them (what `make compose-test` does):
#   docker/base-image.sh && python3 docker/wheelhouse.py build
#   HEXFTC_BASE_IMAGE=hexftc-base:bookworm docker compose -f docker/docker-compose.yml up ...
#
# Every address and port is set here through environment variables (defaults after ":-"),
# so nothing assumes the processes share a loopback interface:
#   HEXFTC_BASE_IMAGE (python:3.11-slim)  the image's base (docker/base-image.sh builds a local one)
#   HEXFTC_API_PORT (14540)        plant -> mission (MAVSDK listens udpin://0.0.0.0:PORT)
#   HEXFTC_COMPANION_PORT (14560)  companion -> plant (signed MAVLink 2)
#   HEXFTC_GCS_HOST / _PORT        plant -> ground station (default: the docker host, 14550)
#   HEXFTC_SPEED (2)               plant speed factor (simulation time / wall time); the plant
#                                  runs in lockstep with the companion, so a slow container
#                                  slows the simulation instead of starving the companion
#   HEXFTC_FAIL_MOTOR (1), HEXFTC_FOLLOWER (orbit: DO_ORBIT; offboard: seed 004 law)
#   HEXFTC_UID / HEXFTC_GID (1000) user the containers run as (your own, to own runs/)
#   HEXFTC_RUNS (../runs)          where the mission's report, the tlog and the truth log go
#                                  (in $HEXFTC_RUNS/compose; relative to this file's folder)
#
# A ground station on the docker host (QGroundControl, MAVProxy: udp 14550) receives the plant:
# on Linux `host.docker.internal` exists only through `extra_hosts: host-gateway` (below; the
# engine maps it to its docker0 address, Docker 20.10 or newer); Docker Desktop has it anyway.
# The GCS must listen on all addresses (QGroundControl does; MAVProxy: --master udpin:0.0.0.0:14550).
#
# The signing key is made fresh for each run by the keygen service into a volume that only the
# plant and the companion mount; it never appears in a log. keygen stays up (idle) until the
# stack stops, since --abort-on-container-exit stops everything when any container exits.
# If the companion dies mid-flight, the plant takes the motors back after COM_OVR_LOSS_T and
# says so (STATUSTEXT, in the mission's output), and the mission reports how the flight ended.
x-hexftc: &hexftc
  image: hexftc:latest
  build:
    context: ..
    dockerfile: docker/Dockerfile
    args:
      BASE_IMAGE: ${HEXFTC_BASE_IMAGE:-python:3.11-slim}
  user: "${HEXFTC_UID:-1000}:${HEXFTC_GID:-1000}"
  networks: [sitl]
  init: true
  stop_grace_period: 10s

services:
  keygen:
    <<: *hexftc
    entrypoint: ["python", "-c"]
    command:
      - |
        import os, secrets, signal, sys
        key = "/keys/companion.key"
        os.umask(0o077)
        try:
            with open(key + ".tmp", "w") as f:
                f.write(secrets.token_hex(32) + "\n")
            os.replace(key + ".tmp", key)
        except OSError as e:
            sys.exit(f"keygen: cannot write {key}: {e.strerror}")
        print("keygen: fresh companion-link key written", flush=True)
        signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
        signal.pause()
    volumes:
      - keys:/keys
    healthcheck:
      test: ["CMD", "test", "-s", "/keys/companion.key"]
      interval: 1s
      timeout: 2s
      retries: 30

  plant:
    <<: *hexftc
    command:
      - plant
      - --api-host=mission
      - --api-port=${HEXFTC_API_PORT:-14540}
      - --gcs-host=${HEXFTC_GCS_HOST:-host.docker.internal}
      - --gcs-port=${HEXFTC_GCS_PORT:-14550}
      - --companion-bind=0.0.0.0
      - --companion-port=${HEXFTC_COMPANION_PORT:-14560}
      - --signing-key=/keys/companion.key
      - --speed-factor=${HEXFTC_SPEED:-2}
      - --lockstep
      - --tlog=/runs/plant.tlog
      - --truth-log=/runs/truth
      - --ready-file=/tmp/plant.ready
    environment:
      HEXFTC_SERVICE: plant
    extra_hosts:
      - "host.docker.internal:host-gateway"
    volumes:
      - keys:/keys:ro
      - ${HEXFTC_RUNS:-../runs}/compose:/runs
    depends_on:
      keygen:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "test", "-s", "/tmp/plant.ready"]
      interval: 1s
      timeout: 2s
      retries: 120
      start_period: 30s

  companion:
    <<: *hexftc
    command:
      - companion
      - --connect=udpout:plant:${HEXFTC_COMPANION_PORT:-14560}
      - --signing-key=/keys/companion.key
      - --ready-file=/tmp/companion.ready
    environment:
      HEXFTC_SERVICE: companion
    volumes:
      - keys:/keys:ro
    depends_on:
      plant:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "test", "-s", "/tmp/companion.ready"]
      interval: 1s
      timeout: 2s
      retries: 120
      start_period: 60s

  mission:
    <<: *hexftc
    command:
      - mission
      - circle
      - --connect=udpin://0.0.0.0:${HEXFTC_API_PORT:-14540}
      - --follower=${HEXFTC_FOLLOWER:-orbit}
      - --fail-motor=${HEXFTC_FAIL_MOTOR:-1}
      - --timeout=60
      - --report=/runs/mission
    environment:
      HEXFTC_SERVICE: mission
    volumes:
      - ${HEXFTC_RUNS:-../runs}/compose:/runs
    depends_on:
      plant:
        condition: service_healthy
      companion:
        condition: service_healthy

networks:
  sitl:
    driver: bridge

volumes:
  keys:
