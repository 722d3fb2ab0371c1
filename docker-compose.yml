# configs/chain5.toml as a distributed swarm: the official Zenoh router image, one container
# per robot, the recorder, and `swarm start`, which sends the run's epoch once every robot and
# the recorder are alive. It starts the run as `swarm launch` does (swarm/node/start.py, the
# same waiting and resend constants): it waits up to 120 s for every liveliness token, repeats
# the epoch until 2 s after it, then exits. Multicast scouting is off; everything connects to
# the router by name.
#
# Secure by default (docs/security.md): first write the formation's secrets, once (again to
# rotate them), then run:
#
#   .venv/bin/swarm secrets configs/chain5.toml --out out/secrets/chain5 \
#       --router-host router --files-at /secrets
#   SWARM_DURATION=60 docker compose up --build      # then, when the robots have exited:
#   docker compose down                              # stops the recorder: out/compose/run.mcap
#   .venv/bin/swarm analyze out/compose/run.mcap --out out/compose
#
# Each service mounts only its own credential (user/password, and the router's access control
# that lets robot X put only X's state and telemetry and declare only X's token, only `start`
# put the start signal, the recorder only listen). No port is published: the router is reachable
# only on this compose network. To reach it from this machine, give the router service
#   ports: ["127.0.0.1:7447:7447"]
# (loopback only). With `swarm secrets --tls`, also mount ca.pem and each party's .key/.pem at
# /secrets. The containers run as root and read the 0600 files; another user would need them.
#
# No Docker engine runs in this repository's CI: tests/test_compose.py validates this file and
# runs the same commands as local processes with freshly generated secrets, `swarm router`
# standing in for the image.

x-swarm: &swarm
  build: .
  image: swarm:0.1.0
  working_dir: /app
  depends_on:
    - router
  stop_signal: SIGINT

services:
  router:
    image: eclipse/zenoh:1.10.2
    command: ["-c", "/secrets/router.json5"]
    volumes:
      - ./out/secrets/chain5/router.json5:/secrets/router.json5:ro
      - ./out/secrets/chain5/users.txt:/secrets/users.txt:ro

  recorder:
    <<: *swarm
    command: ["record", "--formation", "chain5", "--zenoh-config", "/secrets/recorder.json5",
              "--config", "configs/chain5.toml", "--out", "out/compose/run.mcap"]
    volumes:
      - ./configs:/app/configs:ro
      - ./out/compose:/app/out/compose
      - ./out/secrets/chain5/recorder.json5:/secrets/recorder.json5:ro

  start:
    <<: *swarm
    command: ["start", "configs/chain5.toml", "--zenoh-config", "/secrets/start.json5"]
    restart: "no"
    volumes:
      - ./configs:/app/configs:ro
      - ./out/secrets/chain5/start.json5:/secrets/start.json5:ro

  r1:
    <<: *swarm
    command: ["robot", "configs/chain5.toml", "--id", "r1", "--zenoh-config", "/secrets/r1.json5",
              "--duration", "${SWARM_DURATION:-60}"]
    volumes:
      - ./configs:/app/configs:ro
      - ./out/secrets/chain5/r1.json5:/secrets/r1.json5:ro

  r2:
    <<: *swarm
    command: ["robot", "configs/chain5.toml", "--id", "r2", "--zenoh-config", "/secrets/r2.json5",
              "--duration", "${SWARM_DURATION:-60}"]
    volumes:
      - ./configs:/app/configs:ro
      - ./out/secrets/chain5/r2.json5:/secrets/r2.json5:ro

  r3:
    <<: *swarm
    command: ["robot", "configs/chain5.toml", "--id", "r3", "--zenoh-config", "/secrets/r3.json5",
              "--duration", "${SWARM_DURATION:-60}"]
    volumes:
      - ./configs:/app/configs:ro
      - ./out/secrets/chain5/r3.json5:/secrets/r3.json5:ro

  r4:
    <<: *swarm
    command: ["robot", "configs/chain5.toml", "--id", "r4", "--zenoh-config", "/secrets/r4.json5",
              "--duration", "${SWARM_DURATION:-60}"]
    volumes:
      - ./configs:/app/configs:ro
      - ./out/secrets/chain5/r4.json5:/secrets/r4.json5:ro

  r5:
    <<: *swarm
    command: ["robot", "configs/chain5.toml", "--id", "r5", "--zenoh-config", "/secrets/r5.json5",
              "--duration", "${SWARM_DURATION:-60}"]
    volumes:
      - ./configs:/app/configs:ro
      - ./out/secrets/chain5/r5.json5:/secrets/r5.json5:ro
