#!/usr/bin/env bash
# Build the local base image (no image registry needed): Debian bookworm minbase with Python
# 3.11 from Debian's packages, made with debootstrap and `docker import`.
#   docker/build-base.sh [IMAGE]      (default longline-base:bookworm)
# Skips the build when the image already exists (set REBUILD=1 to force).
set -euo pipefail
image=${1:-longline-base:bookworm}
mirror=${DEBIAN_MIRROR:-http://deb.debian.org/debian}
if [ -z "${REBUILD:-}" ] && docker image inspect "$image" >/dev/null 2>&1; then
  echo "base image $image exists (REBUILD=1 to rebuild)"
  exit 0
fi
command -v debootstrap >/dev/null || { echo "debootstrap missing: apt-get install debootstrap" >&2; exit 2; }
root=$(mktemp -d)
trap 'rm -rf "$root"' EXIT
t0=$(date +%s)
debootstrap --variant=minbase \
  --include=python3,python3-venv,ca-certificates,libstdc++6,libgomp1,procps \
  bookworm "$root" "$mirror" >/dev/null
rm -rf "$root"/var/cache/apt/archives/*.deb "$root"/var/lib/apt/lists/*
tar -C "$root" -c . | docker import \
  -c 'ENV LANG=C.UTF-8 PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
  -c 'CMD ["/bin/bash"]' - "$image" >/dev/null
echo "built $image in $(( $(date +%s) - t0 )) s, $(docker image inspect -f '{{.Size}}' "$image" | awk '{printf "%.0f MB", $1/1e6}')"
