# The distributed HiRIL stack: one Zenoh router, simulator workers, the risk gate,
# the learner and simulated operator stations, all from one image (services/Dockerfile).
#
#   services/build-image.sh              # offline-capable image build (see docs/deployment.md)
#   docker compose up -d                 # or docker-compose (v1) up -d
#   docker compose up -d --scale sim=3 --scale operator=2
#
# Networking: host networking (no NAT on the step loop; scaling needs no ports).
# Only the router listens, on $HIRIL_BIND:$HIRIL_PORT (default 127.0.0.1:7447: this machine
# only). For other machines to attach (python -m hiril.learner --zenoh tls/THIS_HOST:7447 ...),
# add services/compose.secure.yaml (TLS + users + ACL) and set HIRIL_BIND=0.0.0.0; a plain
# router on a non-loopback address is refused (anyone who reaches it could drive a car)
# unless HIRIL_INSECURE=1 says the network is trusted.
# Overrides (add with -f): services/compose.bridge.yaml (own network namespace, port
# published), services/compose.secure.yaml (TLS + user/password + ACL).
# Settings come from the environment or an .env file: HIRIL_IMAGE, HIRIL_BASE_IMAGE,
# HIRIL_BIND, HIRIL_PORT, HIRIL_INSECURE, HIRIL_RUN, HIRIL_ZENOH_MODE (peer | client), HIRIL_ALGO, HIRIL_SCENARIO,
# HIRIL_OPERATOR_MODEL. The method's options are the library defaults, the same as
# `python -m hiril.train`'s and `python -m hiril.up`'s (one source: hiril.gate.intervention,
# hiril.agents.options); set one for gate and learner alike in an override file's
# `command:` (e.g. ["gate", "--tau-risk", "0.2", ...]); tests/test_defaults.py checks that
# this file sets none of them.

x-hiril: &hiril
  image: ${HIRIL_IMAGE:-hiril:local}
  build:
    context: .
    dockerfile: services/Dockerfile
    args:
      BASE_IMAGE: ${HIRIL_BASE_IMAGE:-debian:bookworm-slim}
  init: true                 # tini as PID 1: forwards SIGTERM, reaps children
  network_mode: host
  restart: unless-stopped
  stop_grace_period: 15s     # every service exits 0 on SIGTERM after undeclaring
  environment:
    HIRIL_ZENOH: tcp/127.0.0.1:${HIRIL_PORT:-7447}
    HIRIL_LISTEN: tcp/${HIRIL_BIND:-127.0.0.1}:${HIRIL_PORT:-7447}
    HIRIL_INSECURE: ${HIRIL_INSECURE:-0}
    HIRIL_RUN: ${HIRIL_RUN:-default}
    # peer: sim, gate, learner and stations also link to each other directly (the step loop
    # skips the router hop); client: everything through the router.
    HIRIL_ZENOH_MODE: ${HIRIL_ZENOH_MODE:-peer}
    # Where the sims' a_RL and DU are computed (hiril.sim --inference gate | local); empty: the
    # library's default (hiril.sim.worker.SimConfig.inference, docs/distributed.md).
    HIRIL_INFERENCE: ${HIRIL_INFERENCE:-}
  volumes:
    - runs:/app/runs         # run directories, checkpoints, the durable transition log

x-depends-router: &depends-router
  router:
    condition: service_healthy

services:
  router:
    <<: *hiril
    command: ["router"]
    volumes: []
    healthcheck:
      test: ["CMD", "python", "/app/services/healthcheck.py", "router"]
      interval: 5s
      timeout: 10s
      retries: 5
      start_period: 5s

  sim:                       # scalable: docker compose up --scale sim=3
    <<: *hiril
    command: ["sim", "--scenario", "${HIRIL_SCENARIO:-0}",
              "--spool-dir", "/app/runs/sims"]  # local inference: its unacknowledged steps survive a restart
    depends_on: *depends-router
    healthcheck:
      test: ["CMD", "python", "/app/services/healthcheck.py", "sim"]
      interval: 10s
      timeout: 10s
      retries: 3
      start_period: 30s

  gate:
    <<: *hiril
    command: ["gate", "--algo", "${HIRIL_ALGO:-hiril}",
              "--hold-dir", "/app/runs/gate"]  # what it holds for an absent learner survives a gate restart
    depends_on: *depends-router
    healthcheck:
      test: ["CMD", "python", "/app/services/healthcheck.py", "gate"]
      interval: 10s
      timeout: 10s
      retries: 3
      start_period: 30s

  learner:
    <<: *hiril
    command: ["learner", "--algo", "${HIRIL_ALGO:-hiril}", "--run-dir", "runs/${HIRIL_RUN:-default}",
              "--scenario", "${HIRIL_SCENARIO:-0}"]
    depends_on: *depends-router
    healthcheck:
      test: ["CMD", "python", "/app/services/healthcheck.py", "learner"]
      interval: 10s
      timeout: 10s
      retries: 3
      start_period: 30s

  operator:                  # simulated operator station; scalable like sim
    <<: *hiril
    command: ["operator", "--model", "${HIRIL_OPERATOR_MODEL:-expert}"]
    depends_on: *depends-router
    healthcheck:
      test: ["CMD", "python", "/app/services/healthcheck.py", "operator"]
      interval: 10s
      timeout: 10s
      retries: 3
      start_period: 30s

  console:                   # the operator console for people (docs/console.md): docker compose --profile console up -d
    <<: *hiril
    profiles: ["console"]
    # Loopback by default; HIRIL_CONSOLE_HOST=0.0.0.0 needs HIRIL_CONSOLE_TOKEN (the console refuses otherwise).
    command: ["python", "-m", "hiril.console", "--zenoh", "tcp/127.0.0.1:${HIRIL_PORT:-7447}",
              "--run", "${HIRIL_RUN:-default}", "--host", "${HIRIL_CONSOLE_HOST:-127.0.0.1}",
              "--port", "${HIRIL_CONSOLE_PORT:-8080}"]
    environment:
      HIRIL_ZENOH: tcp/127.0.0.1:${HIRIL_PORT:-7447}
      HIRIL_RUN: ${HIRIL_RUN:-default}
      HIRIL_CONSOLE_TOKEN: ${HIRIL_CONSOLE_TOKEN:-}
    volumes: []
    depends_on: *depends-router
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request, sys; urllib.request.urlopen('http://${HIRIL_CONSOLE_HOST:-127.0.0.1}:${HIRIL_CONSOLE_PORT:-8080}/config.json', timeout=5)"]
      interval: 10s
      timeout: 10s
      retries: 3
      start_period: 20s

volumes:
  runs:
