# The roles of `comets up` as services around a Zenoh router, one image (the Dockerfile) for them all,
# every link mutual TLS, every service its own user with only the rights its role needs:
#
#   comets secrets --out secrets --uav karma --uav marvin --uav heron    # once: users, rules, certificates
#   COMETS_EPOCH_NS=$(date +%s%N) docker compose up --build
#
# Environment (all optional): COMETS_MISSION (default demo), COMETS_SCENARIO (gestosa_g520),
# COMETS_EPOCH_NS (simulated t = 0 shared by the world and the agents; set it as above, else each
# starts its own clock), COMETS_ROUTER_PORT (7447 on the host), COMETS_DASHBOARD_PORT (8080 on the
# host's loopback), COMETS_SECRETS (./secrets: what `comets secrets` wrote). The store's database is on the
# `store-data` volume. Running roles on several hosts: docs/deploy.md. The image services (stabiliser,
# georef, tracker, fire) scale: `docker compose up --scale fire=2` runs two fire services that divide the
# UAVs between them (docs/deploy.md, "Several instances of an image service").

x-comets: &comets
  image: comets-z:latest
  build: .
  restart: unless-stopped
  depends_on: [router]
  environment:
    COMETS_MISSION: ${COMETS_MISSION:-demo}
    COMETS_ZENOH__MODE: client
    COMETS_ZENOH__CONNECT: '["tls/router:7447"]'
    COMETS_ZENOH__TLS: /secrets/certs
    COMETS_EPOCH_NS: ${COMETS_EPOCH_NS:-}
    COMETS_LOG: INFO
  volumes: ["${COMETS_SECRETS:-./secrets}:/secrets:ro"]

services:
  router:
    image: eclipse/zenoh:1.10.2          # the same Zenoh as the Python package (eclipse-zenoh==1.10.2)
    command: ["-c", "/secrets/router.json5"]      # tls/[::]:7447, users and rules: `comets secrets`
    volumes: ["${COMETS_SECRETS:-./secrets}:/secrets:ro"]
    ports: ["${COMETS_ROUTER_PORT:-7447}:7447"]
    restart: unless-stopped

  store:
    <<: *comets
    env_file: ${COMETS_SECRETS:-./secrets}/access/store.env
    command: ["store", "--data", "/data"]
    volumes: ["store-data:/data", "${COMETS_SECRETS:-./secrets}:/secrets:ro"]

  world:
    <<: *comets
    env_file: ${COMETS_SECRETS:-./secrets}/access/world.env
    command: ["world", "--scenario", "${COMETS_SCENARIO:-gestosa_g520}"]

  agent-karma:
    <<: *comets
    env_file: ${COMETS_SECRETS:-./secrets}/access/uav-karma.env
    command: ["agent", "--uav", "karma", "--scenario", "${COMETS_SCENARIO:-gestosa_g520}"]

  agent-marvin:
    <<: *comets
    env_file: ${COMETS_SECRETS:-./secrets}/access/uav-marvin.env
    command: ["agent", "--uav", "marvin", "--scenario", "${COMETS_SCENARIO:-gestosa_g520}"]

  agent-heron:
    <<: *comets
    env_file: ${COMETS_SECRETS:-./secrets}/access/uav-heron.env
    command: ["agent", "--uav", "heron", "--scenario", "${COMETS_SCENARIO:-gestosa_g520}"]

  aiip:                     # the image services in one process: each frame decoded once (--scale aiip=2 shares the UAVs)
    <<: *comets
    env_file: ${COMETS_SECRETS:-./secrets}/access/aiip.env
    command: ["services", "run", "stabiliser", "georef", "tracker", "fire"]

  station:                  # the ground consumers: EMS, DACLE, TMS
    <<: *comets
    env_file: ${COMETS_SECRETS:-./secrets}/access/ground.env
    command: ["station", "--consumer", "ems", "--consumer", "dacle", "--consumer", "tms"]

  dashboard:
    <<: *comets
    env_file: [ "${COMETS_SECRETS:-./secrets}/access/ground.env", "${COMETS_SECRETS:-./secrets}/access/dashboard.env" ]
    command: ["dashboard", "--host", "0.0.0.0", "--port", "8080"]
    ports: ["127.0.0.1:${COMETS_DASHBOARD_PORT:-8080}:8080"]     # this host only: the page commands the UAVs

volumes:
  store-data:
