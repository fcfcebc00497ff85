# The roles of `comets up` as services around a Zenoh router, one image (the Dockerfile) for them all.
#
#   COMETS_EPOCH_NS=$(date +%s%N) docker compose up --build
#
# Environment (all optional): COMETS_MISSION (default demo), COMETS_SCENARIO (gestosa_g520),
# COMETS_EPOCH_NS (simulated t = 0 shared by the world and the agents; set it as above, else each
# starts its own clock), COMETS_ROUTER_PORT (7447 on the host), COMETS_DASHBOARD_PORT (8080 on the
# host's loopback). The store's database is on the
# `store-data` volume. Running roles on several hosts: docs/deploy.md.

x-comets: &comets
  image: comets-z:latest
  build: .
  restart: unless-stopped
  depends_on: [router]
  environment:
    COMETS_MISSION: ${COMETS_MISSION:-demo}
    COMETS_ZENOH__MODE: client
    COMETS_ZENOH__CONNECT: '["tcp/router:7447"]'
    COMETS_EPOCH_NS: ${COMETS_EPOCH_NS:-}
    COMETS_LOG: INFO

services:
  router:
    image: eclipse/zenoh:1.10.2          # the same Zenoh as the Python package (eclipse-zenoh==1.10.2)
    command: ["-l", "tcp/[::]:7447", "--no-multicast-scouting"]
    ports: ["${COMETS_ROUTER_PORT:-7447}:7447"]
    restart: unless-stopped

  store:
    <<: *comets
    command: ["store", "--data", "/data"]
    volumes: ["store-data:/data"]

  world:
    <<: *comets
    command: ["world", "--scenario", "${COMETS_SCENARIO:-gestosa_g520}"]

  agent-karma:
    <<: *comets
    command: ["agent", "--uav", "karma", "--scenario", "${COMETS_SCENARIO:-gestosa_g520}"]

  agent-marvin:
    <<: *comets
    command: ["agent", "--uav", "marvin", "--scenario", "${COMETS_SCENARIO:-gestosa_g520}"]

  agent-heron:
    <<: *comets
    command: ["agent", "--uav", "heron", "--scenario", "${COMETS_SCENARIO:-gestosa_g520}"]

  stabiliser:
    <<: *comets
    command: ["aiip", "stabilise-service"]

  georef:
    <<: *comets
    command: ["aiip", "georef-service"]

  tracker:
    <<: *comets
    command: ["aiip", "track-service"]

  fire:
    <<: *comets
    command: ["aiip", "fire-service"]

  ems:
    <<: *comets
    command: ["ems"]

  dacle:
    <<: *comets
    command: ["dacle", "run"]

  tms:
    <<: *comets
    command: ["tms", "run"]

  dashboard:
    <<: *comets
    command: ["dashboard", "--host", "0.0.0.0", "--port", "8080"]
    ports: ["127.0.0.1:${COMETS_DASHBOARD_PORT:-8080}:8080"]     # this host only: the page commands the UAVs

volumes:
  store-data:
