#!/usr/bin/env bash
# CI step (called by .ci/run after pytest): run services/compose-smoke.sh when a Docker
# daemon can be had, else print one loud "SKIPPED compose smoke: <reason>" line and exit 0.
# A smoke that runs and fails exits non-zero (and so fails CI).
#
# Getting a daemon: `docker info` answers -> use it. Else, as root on Debian, install
# Debian's docker.io + docker-compose + debootstrap when missing (bounded), start
# dockerd in the background and wait up to $HIRIL_DOCKERD_WAIT_S (default 60) seconds;
# a dockerd started here is stopped again at the end.
set -uo pipefail
cd "$(dirname "$0")/.."

skip() {
  echo "=================================================================="
  echo "SKIPPED compose smoke: $*"
  echo "=================================================================="
  exit 0
}

need_pkgs=()
command -v dockerd >/dev/null 2>&1 || need_pkgs+=(docker.io)
docker compose version >/dev/null 2>&1 || command -v docker-compose >/dev/null 2>&1 || need_pkgs+=(docker-compose)
command -v debootstrap >/dev/null 2>&1 || need_pkgs+=(debootstrap)
if [ "${#need_pkgs[@]}" -gt 0 ] && ! timeout 20 docker info >/dev/null 2>&1; then
  if [ "$(id -u)" -ne 0 ] || ! command -v apt-get >/dev/null 2>&1; then
    skip "no Docker daemon, and ${need_pkgs[*]} cannot be installed here (needs root and apt-get)"
  fi
  echo "== compose smoke: apt-get install ${need_pkgs[*]}"
  if ! { timeout 300 apt-get update -q >/dev/null \
         && DEBIAN_FRONTEND=noninteractive timeout 600 apt-get install -y -q --no-install-recommends \
              "${need_pkgs[@]}" >/dev/null; }; then
    skip "apt-get install ${need_pkgs[*]} failed"
  fi
fi

dockerd_pid=""
if ! timeout 20 docker info >/dev/null 2>&1; then
  command -v dockerd >/dev/null 2>&1 || skip "no Docker daemon and no dockerd to start"
  [ "$(id -u)" -eq 0 ] || skip "no Docker daemon, and dockerd needs root to start"
  mkdir -p build
  echo "== compose smoke: starting dockerd (log: build/dockerd.log)"
  dockerd >build/dockerd.log 2>&1 &
  dockerd_pid=$!
  trap '[ -n "$dockerd_pid" ] && kill "$dockerd_pid" 2>/dev/null; wait "$dockerd_pid" 2>/dev/null' EXIT
  wait_s="${HIRIL_DOCKERD_WAIT_S:-60}"
  for _ in $(seq "$wait_s"); do
    timeout 5 docker info >/dev/null 2>&1 && break
    kill -0 "$dockerd_pid" 2>/dev/null || break
    sleep 1
  done
  if ! timeout 10 docker info >/dev/null 2>&1; then
    reason="$(tail -n 3 build/dockerd.log | tr '\n' ' ' | cut -c1-300)"
    skip "dockerd did not come up within ${wait_s}s: $reason"
  fi
fi

echo "== compose smoke: $(docker info --format 'Docker {{.ServerVersion}}, storage {{.Driver}}' 2>/dev/null)"
PYTHON="${PYTHON:-python3}" services/compose-smoke.sh
