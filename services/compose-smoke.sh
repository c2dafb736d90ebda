#!/usr/bin/env bash
# Compose smoke test: build the image (offline-capable, cached), run the whole stack
# with host networking on loopback for a bounded time, and check that the learner
# made updates and a simulated operator took over at least once.
#
#   services/compose-smoke.sh            # exit 0 = passed; logs in build/compose-smoke.log
#
# Env: HIRIL_SMOKE_S (default 90: the most seconds to wait for the checks),
#      HIRIL_SMOKE_SIMS / HIRIL_SMOKE_OPERATORS (replicas, default 2 / 1),
#      HIRIL_PORT (router port on 127.0.0.1, default a free one), HIRIL_IMAGE (hiril:local).
# Needs docker with a running daemon and docker compose (v2 plugin or v1 docker-compose).
set -euo pipefail
cd "$(dirname "$0")/.."

smoke_s="${HIRIL_SMOKE_S:-90}"
sims="${HIRIL_SMOKE_SIMS:-2}"
operators="${HIRIL_SMOKE_OPERATORS:-1}"
if [ -z "${HIRIL_PORT:-}" ]; then  # a free loopback port, so a busy 7447 cannot break the smoke
  HIRIL_PORT="$("${PYTHON:-python3}" -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')"
fi
export HIRIL_PORT
export HIRIL_RUN="${HIRIL_RUN:-smoke}"
export HIRIL_IMAGE="${HIRIL_IMAGE:-hiril:local}"
project="hiril-smoke"
log=build/compose-smoke.log
t_start=$(date +%s)

if docker compose version >/dev/null 2>&1; then
  compose=(docker compose)
elif command -v docker-compose >/dev/null 2>&1; then
  compose=(docker-compose)
else
  echo "compose-smoke: neither 'docker compose' nor 'docker-compose' found (apt-get install docker-compose)" >&2
  exit 1
fi
export HIRIL_BIND=127.0.0.1   # loopback only
dc() { "${compose[@]}" --project-name "$project" -f compose.yaml "$@"; }

finish() {
  rc=$?
  mkdir -p build
  dc logs --no-color --timestamps >"$log" 2>&1 || true
  dc down --volumes --timeout 20 >/dev/null 2>&1 || true
  if [ "$rc" -ne 0 ]; then
    echo "compose-smoke: FAILED (rc=$rc); last lines of $log:" >&2
    tail -n 60 "$log" >&2 || true
  fi
  echo "compose-smoke: total $(( $(date +%s) - t_start ))s"
  exit "$rc"
}

t0=$(date +%s)
services/build-image.sh "$HIRIL_IMAGE"
build_s=$(( $(date +%s) - t0 ))

dc down --volumes --timeout 10 >/dev/null 2>&1 || true   # leftovers of an interrupted run
trap finish EXIT
echo "== compose up: router, $sims sim, gate, learner, $operators operator (host network, 127.0.0.1:$HIRIL_PORT)"
dc up --detach --no-build --scale sim="$sims" --scale operator="$operators" 2>&1 | grep -v "^Creating\|^Starting" || true

# Every container healthy (their healthchecks: router port open, liveliness token declared).
deadline=$(( $(date +%s) + 150 ))
while :; do
  ids="$(dc ps -q)"
  states="$(for c in $ids; do docker inspect -f '{{.Name}} {{.State.Status}} {{if .State.Health}}{{.State.Health.Status}}{{else}}none{{end}}' "$c"; done)"
  if [ -n "$ids" ] && ! echo "$states" | grep -qv ' running healthy$'; then
    echo "== all $(echo "$ids" | wc -w) containers healthy after $(( $(date +%s) - t0 - build_s ))s"
    break
  fi
  if [ "$(date +%s)" -ge "$deadline" ]; then
    echo "compose-smoke: containers not healthy within 150 s:" >&2; echo "$states" >&2
    exit 1
  fi
  sleep 3
done

echo "== watching metrics for up to ${smoke_s}s"
# The gate runs the library's takeover rule: the budget threshold and its minimum hold.
min_hold="$("${PYTHON:-python3}" -c 'from hiril.gate.intervention import InterventionConfig as I; print(I().min_hold_steps)')"
docker run --rm --network host --entrypoint python "$HIRIL_IMAGE" /app/services/smoke_check.py \
  --zenoh "tcp/127.0.0.1:$HIRIL_PORT" --run "$HIRIL_RUN" --timeout-s "$smoke_s" \
  --need learner:train/updates --need gate:human/grants --need gate:human/human_steps \
  --need station:station/actions \
  --expect gate:gate/threshold_budget=1 --expect "gate:gate/min_hold_steps=$min_hold" \
  --expect gate:gate/takeover_score_random=0

# No service may have crashed and been restarted by the restart policy.
restarts="$(for c in $(dc ps -q); do docker inspect -f '{{.Name}} {{.RestartCount}}' "$c"; done | awk '$2 > 0')"
if [ -n "$restarts" ]; then
  echo "compose-smoke: containers restarted during the run (crashed):" >&2; echo "$restarts" >&2
  exit 1
fi
# SIGTERM must stop every service cleanly (exit 0).
dc stop --timeout 20 >/dev/null 2>&1
bad="$(for c in $(dc ps -q); do docker inspect -f '{{.Name}} {{.State.ExitCode}}' "$c"; done | awk '$2 != 0')"
if [ -n "$bad" ]; then
  echo "compose-smoke: services did not exit 0 on SIGTERM:" >&2; echo "$bad" >&2
  exit 1
fi
echo "compose-smoke: PASSED (image build ${build_s}s, stack up + checks $(( $(date +%s) - t0 - build_s ))s)"
