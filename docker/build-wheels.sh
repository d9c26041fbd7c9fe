#!/usr/bin/env bash
# Build longline's wheel and download every dependency's wheel (on the host, where the package
# registry is reachable), for a Docker build with no network inside:
#   docker/wheels/deps/   the dependencies' wheels (one image layer: cached while they are the same)
#   docker/wheels/app/    longline's own wheel (the layer that changes with every commit)
# The dependencies are fetched again only when pyproject.toml changes (FRESH=1: always).
# The wheels are reproducible: the same tree gives the same bytes (zip times from
# SOURCE_DATE_EPOCH, not from the checkout's file times), so Docker reuses the app layer and the
# kernel compile after it (docker/Dockerfile) for a tree it has built before, in any clone.
set -euo pipefail
cd "$(dirname "$0")/.."
export SOURCE_DATE_EPOCH=${SOURCE_DATE_EPOCH:-315532800}  # 1980-01-01, the earliest zip time
py=${PYTHON:-python3}
stamp=$(sha256sum pyproject.toml | cut -c1-16)
if [ "${FRESH:-0}" = 1 ] || [ "$(cat docker/wheels/deps/.stamp 2>/dev/null)" != "$stamp" ]; then
  rm -rf docker/wheels
  mkdir -p docker/wheels/deps docker/wheels/app
  "$py" -m pip wheel --quiet --wheel-dir docker/wheels/deps .
  rm -f docker/wheels/deps/longline-*.whl
  echo "$stamp" > docker/wheels/deps/.stamp
else
  rm -rf docker/wheels/app
  mkdir -p docker/wheels/app
fi
"$py" -m pip wheel --quiet --no-deps --wheel-dir docker/wheels/app .
echo "wheels: $(ls docker/wheels/deps | wc -l) dependencies, $(du -sh docker/wheels | cut -f1); $(ls docker/wheels/app)"
