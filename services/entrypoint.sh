#!/bin/sh
# Entrypoint of the HiRIL image: `ROLE [ARGS...]` runs `python -m hiril.ROLE ARGS...`.
#
# ROLE: router | sim | gate | learner | operator | console | train | up | evaluate,
#       or `python ...` / `sh ...` to run something else in the image.
# Fills in the flags a compose deployment shares, unless ARGS already give them:
#   router:              --listen  $HIRIL_LISTEN  (default tcp/127.0.0.1:7447: this machine only),
#                        --insecure when HIRIL_INSECURE=1 (an open router on a non-loopback address),
#                        --exposed-on $HIRIL_EXPOSED_ON when set (a bridge's published host address)
#   sim gate learner operator console:
#                        --zenoh   $HIRIL_ZENOH   (default tcp/127.0.0.1:7447)
#                        --run     $HIRIL_RUN     (default "default")
#                        --zenoh-mode $HIRIL_ZENOH_MODE (when set: client or peer)
#   sim:                 --worker-id sim-<container id>, --seed <from the container id>,
#                        --inference $HIRIL_INFERENCE (when set: gate or local)
#   operator:            --station-id op-<container id>
#   console:             --console-id console-<container id> (its page: --host/--port, default 127.0.0.1:8080)
# An id made here is also written to $HIRIL_IDENT_FILE (default /tmp/hiril-ident), which
# services/healthcheck.py reads. HIRIL_ENTRYPOINT_PRINT=1 prints the command instead of
# running it (to see what a compose service will run).
# The container id (12 hex) is stable across restarts of one container and differs
# between replicas, so `docker compose up --scale sim=3` gives three distinct workers
# (also with host networking, where hostname and pid are the same in every replica).
set -eu
ident_file="${HIRIL_IDENT_FILE:-/tmp/hiril-ident}"

if [ "$#" -eq 0 ]; then
  echo "entrypoint: give a role: router, sim, gate, learner, operator, console, train, up, evaluate, python or sh" >&2
  exit 2
fi
role="$1"; shift

has_flag() {  # has_flag FLAG ARGS...: is --flag or --flag=... among ARGS?
  flag="$1"; shift
  for a in "$@"; do
    case "$a" in "$flag"|"$flag"=*) return 0 ;; esac
  done
  return 1
}

container_id() {  # 12 hex chars: this container's id, else a random one
  cid="$(grep -o 'containers/[0-9a-f]\{64\}' "${HIRIL_MOUNTINFO:-/proc/self/mountinfo}" 2>/dev/null | head -n 1 | cut -c12-23 || true)"
  if [ -z "$cid" ]; then
    cid="$(od -An -N6 -tx1 /dev/urandom | tr -d ' \n')"
  fi
  echo "$cid"
}

case "$role" in
  python|python3) exec python "$@" ;;
  sh|bash) exec /bin/sh "$@" ;;
  router)
    has_flag --listen "$@" || set -- --listen "${HIRIL_LISTEN:-tcp/127.0.0.1:7447}" "$@"
    if [ "${HIRIL_INSECURE:-0}" = 1 ] && ! has_flag --insecure "$@"; then
      set -- --insecure "$@"
    fi
    if [ -n "${HIRIL_EXPOSED_ON:-}" ] && ! has_flag --exposed-on "$@"; then
      set -- --exposed-on "$HIRIL_EXPOSED_ON" "$@"
    fi
    ;;
  sim|gate|learner|operator|console)
    has_flag --zenoh "$@" || set -- --zenoh "${HIRIL_ZENOH:-tcp/127.0.0.1:7447}" "$@"
    has_flag --run "$@" || set -- --run "${HIRIL_RUN:-default}" "$@"
    if [ -n "${HIRIL_ZENOH_MODE:-}" ] && ! has_flag --zenoh-mode "$@"; then
      set -- --zenoh-mode "$HIRIL_ZENOH_MODE" "$@"
    fi
    cid="$(container_id)"
    if [ "$role" = sim ]; then
      has_flag --worker-id "$@" || { set -- --worker-id "sim-$cid" "$@"; echo "sim-$cid" > "$ident_file"; }
      # 7 hex digits fit a positive 32-bit int.
      has_flag --seed "$@" || set -- --seed "$(printf '%d' "0x$(echo "$cid" | cut -c1-7)")" "$@"
      if [ -n "${HIRIL_INFERENCE:-}" ] && ! has_flag --inference "$@"; then
        set -- --inference "$HIRIL_INFERENCE" "$@"
      fi
    elif [ "$role" = operator ]; then
      has_flag --station-id "$@" || { set -- --station-id "op-$cid" "$@"; echo "op-$cid" > "$ident_file"; }
    elif [ "$role" = console ]; then
      has_flag --console-id "$@" || { set -- --console-id "console-$cid" "$@"; echo "console-$cid" > "$ident_file"; }
    fi
    ;;
  train|up|evaluate) ;;
  *)
    echo "entrypoint: unknown role '$role'; use router, sim, gate, learner, operator, console, train, up, evaluate, python or sh" >&2
    exit 2
    ;;
esac
if [ "${HIRIL_ENTRYPOINT_PRINT:-0}" = 1 ]; then
  echo python -m "hiril.$role" "$@"
  exit 0
fi
exec python -m "hiril.$role" "$@"
