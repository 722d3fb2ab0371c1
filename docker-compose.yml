# chain5 as a distributed swarm, one container per robot. Written by
#
#   swarm compose configs/chain5.toml --out FILE
#
# Do not edit: change the config or the options and write it again. Paths and commands are
# relative to this file's directory.
#
# The official Zenoh router image, the robots, the recorder, `swarm start`, which sends the
# run's epoch once every robot and the recorder are alive, and `swarm analyze`. The starter
# starts the run as `swarm launch` does (swarm/node/start.py, the same waiting and resend
# constants): it waits up to 120 s for every liveliness token, repeats the epoch until 2 s after
# it, then exits. Multicast scouting is off; everything connects to the router by name.
#
# Run it (secure by default, docs/security.md: write the formation's secrets once, again to
# rotate them; the output directory must exist and be yours):
#
#   swarm secrets configs/chain5.toml --out out/secrets/chain5 --router-host router \
#       --files-at /secrets
#   mkdir -p out/compose
#   SWARM_UID=$(id -u) SWARM_GID=$(id -g) docker compose up --build
#
# It ends by itself after 60 s of run (the duration of configs/chain5.toml, which every service
# reads): the robots stop, the recorder closes out/compose/run.mcap 2 s after the run, the
# analysis writes out/compose/summary.json, report.md and plots, and the router stops once its
# last client has left. The processes run as SWARM_UID:SWARM_GID (default 1000:1000), so the
# files are yours and each container can read its own 0600 credential. To look again:
#
#   swarm analyze out/compose/run.mcap
#
# Each service mounts only its own credential (the router's access control lets robot X put only
# X's state and telemetry and declare only X's token, only `start` put the start signal, the
# recorder only listen). No port is published: the router is reachable only on this compose
# network; to reach it from this machine (loopback only), give the router service
#
#   ports: ["127.0.0.1:7447:7447"]
#
# Healthchecks: the router listens on its port, each client is connected to it.

services:
  router:
    image: eclipse/zenoh:1.10.2
    user: "${SWARM_UID:-1000}:${SWARM_GID:-1000}"
    entrypoint:
      - /bin/sh
      - "-c"
      - |
        "$$@" &
        pid=$$!
        trap 'kill -TERM $$pid 2>/dev/null' INT TERM
        seen=0; idle=0; waited=0; done=0
        while kill -0 $$pid 2>/dev/null; do
          n=$$(cat /proc/net/tcp /proc/net/tcp6 2>/dev/null | grep -cE ':1D17 [0-9A-F]+:[0-9A-F]+ 01 ')
          if [ "$$n" -gt 0 ]; then seen=1; idle=0
          elif [ $$seen = 1 ]; then idle=$$((idle + 1))
          else waited=$$((waited + 1))
          fi
          if [ $$done = 0 ] && { [ $$idle -ge 3 ] || [ $$waited -ge 180 ]; }; then
            if [ $$seen = 1 ]; then echo "router: every client has left; stopping"
            else echo "router: no client in 180 s; stopping"; fi
            done=1; kill -TERM $$pid
          fi
          sleep 1
        done
        wait $$pid; code=$$?
        [ $$done = 1 ] && [ $$seen = 1 ] && exit 0
        exit $$code
      - router
    command: ["/zenohd", "-c", "/secrets/router.json5"]
    volumes:
      - ./out/secrets/chain5/router.json5:/secrets/router.json5:ro
      - ./out/secrets/chain5/users.txt:/secrets/users.txt:ro
    healthcheck:
      test: ["CMD", "grep", "-qsE", ":1D17 [0-9A-F]+:0000 0A", "/proc/net/tcp", "/proc/net/tcp6"]
      interval: 2s
      timeout: 2s
      retries: 3
      start_period: 30s

  recorder:
    build: .
    image: swarm:0.1.0
    user: "${SWARM_UID:-1000}:${SWARM_GID:-1000}"
    command: ["record", "--formation", "chain5", "--zenoh-config", "/secrets/recorder.json5",
              "--config", "configs/chain5.toml", "--out", "out/compose/run.mcap",
              "--until", "62", "--duration", "240"]
    volumes:
      - ./configs/chain5.toml:/app/configs/chain5.toml:ro
      - ./out/compose:/app/out/compose
      - ./out/secrets/chain5/recorder.json5:/secrets/recorder.json5:ro
    depends_on:
      router:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "grep", "-qsE", " [0-9A-F]+:1D17 01 ", "/proc/net/tcp", "/proc/net/tcp6"]
      interval: 2s
      timeout: 2s
      retries: 3
      start_period: 30s
    stop_signal: SIGINT

  r1:
    build: .
    image: swarm:0.1.0
    user: "${SWARM_UID:-1000}:${SWARM_GID:-1000}"
    command: ["robot", "configs/chain5.toml", "--id", "r1", "--zenoh-config", "/secrets/r1.json5"]
    volumes:
      - ./configs/chain5.toml:/app/configs/chain5.toml:ro
      - ./out/secrets/chain5/r1.json5:/secrets/r1.json5:ro
    depends_on:
      router:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "grep", "-qsE", " [0-9A-F]+:1D17 01 ", "/proc/net/tcp", "/proc/net/tcp6"]
      interval: 2s
      timeout: 2s
      retries: 3
      start_period: 30s
    stop_signal: SIGINT

  r2:
    build: .
    image: swarm:0.1.0
    user: "${SWARM_UID:-1000}:${SWARM_GID:-1000}"
    command: ["robot", "configs/chain5.toml", "--id", "r2", "--zenoh-config", "/secrets/r2.json5"]
    volumes:
      - ./configs/chain5.toml:/app/configs/chain5.toml:ro
      - ./out/secrets/chain5/r2.json5:/secrets/r2.json5:ro
    depends_on:
      router:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "grep", "-qsE", " [0-9A-F]+:1D17 01 ", "/proc/net/tcp", "/proc/net/tcp6"]
      interval: 2s
      timeout: 2s
      retries: 3
      start_period: 30s
    stop_signal: SIGINT

  r3:
    build: .
    image: swarm:0.1.0
    user: "${SWARM_UID:-1000}:${SWARM_GID:-1000}"
    command: ["robot", "configs/chain5.toml", "--id", "r3", "--zenoh-config", "/secrets/r3.json5"]
    volumes:
      - ./configs/chain5.toml:/app/configs/chain5.toml:ro
      - ./out/secrets/chain5/r3.json5:/secrets/r3.json5:ro
    depends_on:
      router:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "grep", "-qsE", " [0-9A-F]+:1D17 01 ", "/proc/net/tcp", "/proc/net/tcp6"]
      interval: 2s
      timeout: 2s
      retries: 3
      start_period: 30s
    stop_signal: SIGINT

  r4:
    build: .
    image: swarm:0.1.0
    user: "${SWARM_UID:-1000}:${SWARM_GID:-1000}"
    command: ["robot", "configs/chain5.toml", "--id", "r4", "--zenoh-config", "/secrets/r4.json5"]
    volumes:
      - ./configs/chain5.toml:/app/configs/chain5.toml:ro
      - ./out/secrets/chain5/r4.json5:/secrets/r4.json5:ro
    depends_on:
      router:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "grep", "-qsE", " [0-9A-F]+:1D17 01 ", "/proc/net/tcp", "/proc/net/tcp6"]
      interval: 2s
      timeout: 2s
      retries: 3
      start_period: 30s
    stop_signal: SIGINT

  r5:
    build: .
    image: swarm:0.1.0
    user: "${SWARM_UID:-1000}:${SWARM_GID:-1000}"
    command: ["robot", "configs/chain5.toml", "--id", "r5", "--zenoh-config", "/secrets/r5.json5"]
    volumes:
      - ./configs/chain5.toml:/app/configs/chain5.toml:ro
      - ./out/secrets/chain5/r5.json5:/secrets/r5.json5:ro
    depends_on:
      router:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "grep", "-qsE", " [0-9A-F]+:1D17 01 ", "/proc/net/tcp", "/proc/net/tcp6"]
      interval: 2s
      timeout: 2s
      retries: 3
      start_period: 30s
    stop_signal: SIGINT

  start:
    build: .
    image: swarm:0.1.0
    user: "${SWARM_UID:-1000}:${SWARM_GID:-1000}"
    command: ["start", "configs/chain5.toml", "--zenoh-config", "/secrets/start.json5"]
    volumes:
      - ./configs/chain5.toml:/app/configs/chain5.toml:ro
      - ./out/secrets/chain5/start.json5:/secrets/start.json5:ro
    depends_on:
      recorder:
        condition: service_healthy
      r1:
        condition: service_healthy
      r2:
        condition: service_healthy
      r3:
        condition: service_healthy
      r4:
        condition: service_healthy
      r5:
        condition: service_healthy
    restart: "no"
    stop_signal: SIGINT

  analyze:
    build: .
    image: swarm:0.1.0
    user: "${SWARM_UID:-1000}:${SWARM_GID:-1000}"
    command: ["analyze", "out/compose/run.mcap", "--out", "out/compose", "--quiet"]
    volumes:
      - ./out/compose:/app/out/compose
    depends_on:
      recorder:
        condition: service_completed_successfully
    restart: "no"
