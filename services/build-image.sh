#!/usr/bin/env bash
# Build the HiRIL image with no network inside the build:
#
#   services/build-image.sh [TAG]           # default TAG: $HIRIL_IMAGE or hiril:local
#
# 1. services/wheelhouse.sh   -> build/wheelhouse (pip download on the host; cached)
# 2. services/base-image.sh   -> a base image (pulled, or a debootstrap stand-in; cached)
# 3. docker build -f services/Dockerfile . (layer cache: a code edit rebuilds one layer)
# Air-gapped: run step 1 where PyPI is reachable, carry build/wheelhouse over, then
# run this script there (step 1 sees its stamp and does nothing).
set -euo pipefail
cd "$(dirname "$0")/.."

tag="${1:-${HIRIL_IMAGE:-hiril:local}}"
t0=$(date +%s)
services/wheelhouse.sh build/wheelhouse
base="$(services/base-image.sh)"
echo "== docker build $tag FROM $base"
# DOCKER_BUILDKIT=0: the classic builder ships with every daemon (Debian's docker.io
# has no buildx plugin); this Dockerfile needs nothing from BuildKit.
mkdir -p build
if ! DOCKER_BUILDKIT=0 docker build --file services/Dockerfile --build-arg "BASE_IMAGE=$base" --tag "$tag" . \
     >build/image-build.log 2>&1; then
  echo "docker build failed; last lines of build/image-build.log:" >&2
  tail -n 30 build/image-build.log >&2
  exit 1
fi
echo "== built $tag in $(( $(date +%s) - t0 ))s ($(docker image inspect -f '{{.Size}}' "$tag" | awk '{printf "%.0f MB", $1/1e6}'))"
