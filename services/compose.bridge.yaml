# Override: the stack in its own network namespace instead of the host's.
#   docker compose -f compose.yaml -f services/compose.bridge.yaml up -d --scale sim=3
# The router sits on Docker's bridge network with its port published on the host at
# $HIRIL_BIND:$HIRIL_PORT (default 127.0.0.1:7447); every other service shares the router's
# namespace (network_mode service:router) and reaches it on 127.0.0.1, so scaling needs no DNS.
# Inside its namespace the router listens on every interface (the published port arrives
# there); the exposure check uses the published address instead (HIRIL_EXPOSED_ON), so a
# non-loopback HIRIL_BIND still needs the secure overlay or HIRIL_INSECURE=1.
services:
  router:
    network_mode: bridge
    environment:
      HIRIL_LISTEN: tcp/0.0.0.0:${HIRIL_PORT:-7447}
      HIRIL_EXPOSED_ON: ${HIRIL_BIND:-127.0.0.1}
    ports:
      - "${HIRIL_BIND:-127.0.0.1}:${HIRIL_PORT:-7447}:${HIRIL_PORT:-7447}"
  sim:
    network_mode: "service:router"
  gate:
    network_mode: "service:router"
  learner:
    network_mode: "service:router"
  operator:
    network_mode: "service:router"
