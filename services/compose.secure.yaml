# Override: TLS + user/password + ACL on the Zenoh router (off by default; this is the switch).
#   services/zenoh/make-secrets.sh                  # once: CA, router cert, users, client configs
#   docker compose -f compose.yaml -f services/compose.secure.yaml up -d
# The router loads services/zenoh/router-secure.json5 (TLS only, users.txt, the ACL);
# every client loads its own build/zenoh-secrets/client-<user>.json5 (CA + password).
# Both reach zenoh through $HIRIL_ZENOH_CONFIG, which hiril.transport.session merges
# under the endpoint flags. Stations are named principals in the ACL: one operator
# replica here (op-0); add op-1 as a second service, or more users (see the json5).
x-secrets: &secrets
  - "${HIRIL_SECRETS:-./build/zenoh-secrets}:/app/secrets:ro"

services:
  router:
    environment:
      HIRIL_LISTEN: tls/${HIRIL_BIND:-0.0.0.0}:${HIRIL_PORT:-7447}
      HIRIL_ZENOH_CONFIG: /app/services/zenoh/router-secure.json5
    volumes: *secrets
  sim:
    environment:
      HIRIL_ZENOH: tls/127.0.0.1:${HIRIL_PORT:-7447}
      HIRIL_ZENOH_MODE: client  # every link through the router's TLS + ACL
      HIRIL_ZENOH_CONFIG: /app/secrets/client-sim.json5
    volumes: *secrets
  gate:
    environment:
      HIRIL_ZENOH: tls/127.0.0.1:${HIRIL_PORT:-7447}
      HIRIL_ZENOH_MODE: client  # every link through the router's TLS + ACL
      HIRIL_ZENOH_CONFIG: /app/secrets/client-gate.json5
    volumes: *secrets
  learner:
    environment:
      HIRIL_ZENOH: tls/127.0.0.1:${HIRIL_PORT:-7447}
      HIRIL_ZENOH_MODE: client  # every link through the router's TLS + ACL
      HIRIL_ZENOH_CONFIG: /app/secrets/client-learner.json5
    volumes: *secrets
  operator:
    command: ["operator", "--model", "${HIRIL_OPERATOR_MODEL:-expert}", "--station-id", "op-0"]
    environment:
      HIRIL_ZENOH: tls/127.0.0.1:${HIRIL_PORT:-7447}
      HIRIL_ZENOH_MODE: client  # every link through the router's TLS + ACL
      HIRIL_ZENOH_CONFIG: /app/secrets/client-op-0.json5
    volumes: *secrets
