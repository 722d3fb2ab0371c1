# configs/chain5.toml as a distributed swarm: the official Zenoh router image, one container
# per robot, the recorder, and `swarm start`, which sends the run's epoch once every robot and
# the recorder are alive. Multicast scouting is off; everything connects to tcp/router:7447.
#
#   SWARM_DURATION=60 docker compose up --build      # then, when the robots have exited:
#   docker compose down                              # stops the recorder: out/compose/run.mcap
#   .venv/bin/swarm analyze out/compose/run.mcap --out out/compose
#
# No Docker engine runs in this repository's CI: tests/test_compose.py validates this file and
# runs the same commands as local processes, with `swarm router` standing in for the image.

x-swarm: &swarm
  build: .
  image: swarm:0.1.0
  working_dir: /app
  volumes:
    - ./configs:/app/configs:ro
    - ./out:/app/out
  depends_on:
    - router
  stop_signal: SIGINT

services:
  router:
    image: eclipse/zenoh:1.10.2
    command: ["-c", "/etc/zenoh/router.json5"]
    volumes:
      - ./configs/zenoh/router.json5:/etc/zenoh/router.json5:ro
    ports:
      - "7447:7447"

  recorder:
    <<: *swarm
    command: ["record", "--formation", "chain5", "--connect", "tcp/router:7447",
              "--config", "configs/chain5.toml", "--out", "out/compose/run.mcap"]

  start:
    <<: *swarm
    command: ["start", "configs/chain5.toml", "--connect", "tcp/router:7447"]
    restart: "no"

  r1:
    <<: *swarm
    command: ["robot", "configs/chain5.toml", "--id", "r1", "--connect", "tcp/router:7447",
              "--duration", "${SWARM_DURATION:-60}"]

  r2:
    <<: *swarm
    command: ["robot", "configs/chain5.toml", "--id", "r2", "--connect", "tcp/router:7447",
              "--duration", "${SWARM_DURATION:-60}"]

  r3:
    <<: *swarm
    command: ["robot", "configs/chain5.toml", "--id", "r3", "--connect", "tcp/router:7447",
              "--duration", "${SWARM_DURATION:-60}"]

  r4:
    <<: *swarm
    command: ["robot", "configs/chain5.toml", "--id", "r4", "--connect", "tcp/router:7447",
              "--duration", "${SWARM_DURATION:-60}"]

  r5:
    <<: *swarm
    command: ["robot", "configs/chain5.toml", "--id", "r5", "--connect", "tcp/router:7447",
              "--duration", "${SWARM_DURATION:-60}"]
