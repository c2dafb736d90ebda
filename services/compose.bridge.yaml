# Override: the stack in its own network namespace instead of the host's.
#   docker compose -f compose.yaml -f services/compose.bridge.yaml up -d --scale sim=3
# The router sits on Docker's bridge network with its port published on the host
# ($HIRIL_PORT, default 7447); every other service shares the router's namespace
# (network_mode service:router) and reaches it on 127.0.0.1, so scaling needs no DNS.
services:
  router:
    network_mode: bridge
    ports:
      - "${HIRIL_PORT:-7447}:${HIRIL_PORT:-7447}"
  sim:
    network_mode: "service:router"
  gate:
    network_mode: "service:router"
  learner:
    network_mode: "service:router"
  operator:
    network_mode: "service:router"
