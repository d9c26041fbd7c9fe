#!/usr/bin/env bash
# Build longline's wheel and download every dependency's wheel into docker/wheels (on the host,
# where the package registry is reachable), for a build with no network inside.
set -euo pipefail
cd "$(dirname "$0")/.."
py=${PYTHON:-python3}
rm -rf docker/wheels
mkdir -p docker/wheels
"$py" -m pip wheel --quiet --wheel-dir docker/wheels .
echo "wheels: $(ls docker/wheels | wc -l) files, $(du -sh docker/wheels | cut -f1)"
