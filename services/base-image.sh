#!/usr/bin/env bash
# Print the tag of a base image the HiRIL image can build FROM, making one if needed.
#
#   BASE="$(services/base-image.sh)"      # logs go to stderr, the tag to stdout
#
# 1. $HIRIL_BASE_IMAGE (default debian:bookworm-slim) if it is present locally or
#    can be pulled within $HIRIL_PULL_TIMEOUT_S (default 60) seconds. With
#    HIRIL_BASE_IMAGE unset, a stand-in made before (2.) wins over a pull attempt.
# 2. Otherwise (no registry reachable, e.g. Docker Hub blocked or air-gapped) a
#    stand-in: Debian bookworm made with debootstrap from a Debian mirror
#    ($HIRIL_DEBIAN_MIRROR, default http://deb.debian.org/debian) and `docker import`ed
#    as hiril-base:bookworm-<hash>. The hash covers the package list, so the import
#    is cached by tag and a rerun is instant. It already holds Python 3.11 and the
#    shared libraries libsumo's wheel loads at import (libX11, libXext, libXrender,
#    libGL, libatomic), so the image build then needs no network at all.
# Needs: docker; for the stand-in also debootstrap (apt-get install debootstrap) and root.
set -euo pipefail

want="${HIRIL_BASE_IMAGE:-debian:bookworm-slim}"
pull_timeout="${HIRIL_PULL_TIMEOUT_S:-60}"
mirror="${HIRIL_DEBIAN_MIRROR:-http://deb.debian.org/debian}"
# Keep in step with RUNTIME_PACKAGES in services/Dockerfile.
packages="python3,python3-venv,libx11-6,libxext6,libxrender1,libgl1,libatomic1,ca-certificates"

log() { echo "base-image: $*" >&2; }

tag="hiril-base:bookworm-$(echo "$packages $mirror" | sha256sum | cut -c1-12)"
if docker image inspect "$want" >/dev/null 2>&1; then
  log "using local $want"; echo "$want"; exit 0
fi
# A stand-in made before is used at once unless a base was asked for by name.
if [ -z "${HIRIL_BASE_IMAGE:-}" ] && docker image inspect "$tag" >/dev/null 2>&1; then
  log "using cached stand-in $tag (set HIRIL_BASE_IMAGE to try a registry again)"; echo "$tag"; exit 0
fi
if timeout "$pull_timeout" docker pull --quiet "$want" >/dev/null 2>&1; then
  log "pulled $want"; echo "$want"; exit 0
fi
log "cannot pull $want within ${pull_timeout}s; using a debootstrap stand-in"

if docker image inspect "$tag" >/dev/null 2>&1; then
  log "using cached stand-in $tag"; echo "$tag"; exit 0
fi
if ! command -v debootstrap >/dev/null; then
  log "debootstrap is missing: apt-get install debootstrap (or set HIRIL_BASE_IMAGE to an image you have)"
  exit 1
fi
if [ "$(id -u)" -ne 0 ]; then
  log "debootstrap needs root; rerun as root or set HIRIL_BASE_IMAGE to an image you have"
  exit 1
fi
root="$(mktemp -d /tmp/hiril-rootfs.XXXXXX)"
cleanup() {  # debootstrap mounts proc/sys inside the root; never rm through a mount
  umount -R "$root/proc" "$root/sys" 2>/dev/null || true
  rm -rf --one-file-system "$root" "$root.log"
}
trap cleanup EXIT
t0=$(date +%s)
log "debootstrap bookworm into $root from $mirror (a few minutes)"
debootstrap --variant=minbase --include="$packages" bookworm "$root" "$mirror" >"$root.log" 2>&1 || {
  log "debootstrap failed; last lines of $root.log:"; tail -n 20 "$root.log" >&2; exit 1; }
rm -f "$root.log"
# Trim what an image never needs.
rm -rf "$root"/var/cache/apt/archives/*.deb "$root"/var/lib/apt/lists/* \
       "$root"/usr/share/doc/* "$root"/usr/share/man/* "$root"/usr/share/locale/*
tar -C "$root" --numeric-owner --exclude=./proc/* --exclude=./sys/* -c . | docker import \
  --change 'ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
  --change 'ENV LANG=C.UTF-8' \
  --change 'CMD ["/bin/bash"]' \
  --message "debootstrap bookworm minbase + $packages" - "$tag" >/dev/null
log "imported $tag in $(( $(date +%s) - t0 ))s ($(docker image inspect -f '{{.Size}}' "$tag" | awk '{printf "%.0f MB", $1/1e6}'))"
echo "$tag"
