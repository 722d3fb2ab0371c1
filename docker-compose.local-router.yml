# The project's own router in place of the official eclipse/zenoh image, where that image cannot
# be pulled (no registry, as on the machines tools/compose-check runs on). Same secrets, same
# entrypoint (it stops the router once every client has left), the swarm image:
#
#   docker compose -f docker-compose.yml -f docker-compose.local-router.yml up --build
services:
  router:
    build: .
    image: swarm:0.1.0
    command: ["swarm", "router", "--zenoh-config", "/secrets/router.json5"]
