#!/usr/bin/env bash
# Smoke test of the docker compose stack, on a Docker engine without an image registry:
# build the base image from Debian's packages (cached), the longline image from host-built
# wheels, bring the stack up, upload the example mission over Zenoh from the host, start it,
# wait for the landing and check summary.json in the log volume; then fly again and cut the
# companion off the network mid-flight: the plant's failsafe must land. Always tears down.
# Zenoh is secured (docker/zenoh/, docs/security.md): the host's commands use the operator's
# example credentials; a client without credentials and an observer are refused.
#   docker/smoke.sh            exit 0 pass, 1 fail, 77 no Docker engine
set -euo pipefail
cd "$(dirname "$0")/.."
here=$(pwd)
if ! docker info >/dev/null 2>&1; then
  echo "smoke: no Docker engine answers: skipped" >&2
  exit 77
fi
command -v longline >/dev/null || {
  echo "smoke: the host's longline command is not on PATH (run it from the venv: PATH=\$PWD/.venv/bin:\$PATH docker/smoke.sh)" >&2
  exit 1
}
if docker compose version >/dev/null 2>&1; then compose_bin=(docker compose); else compose_bin=(docker-compose); fi
project=${SMOKE_PROJECT:-longline-smoke}
vehicle=smoke1
zenoh=tcp/127.0.0.1:${SMOKE_ZENOH_PORT:-7447}
compose=("${compose_bin[@]}" -p "$project" -f "$here/docker/compose.yaml" --env-file "$here/docker/local.env")
export VEHICLE=$vehicle PLANT_CLOCK=${PLANT_CLOCK:-lockstep}
zdir=${ZENOH_SECURITY:-$here/docker/zenoh}
export ZENOH_SECURITY=$zdir
chmod 600 "$zdir"/users.txt "$zdir"/*.cred   # a git checkout makes them 644; they are refused so
export LONGLINE_ZENOH_CREDENTIALS=$zdir/operator.cred
say() { printf '[smoke %5ss] %s\n' "$(( $(date +%s) - t_start ))" "$*"; }
t_start=$(date +%s)
deadline() { [ "$(date +%s)" -lt "$1" ] || { say "FAIL: $2"; exit 1; }; }
cleanup() {
  "${compose[@]}" logs --no-color > "${SMOKE_LOGS:-/tmp/longline-smoke.log}" 2>&1 || true
  "${compose[@]}" down -v --remove-orphans >/dev/null 2>&1 || true
}
trap cleanup EXIT

docker/build-base.sh longline-base:bookworm
docker/build-wheels.sh
t_build=$(date +%s)
docker build -q -f docker/Dockerfile --build-arg BASE=longline-base:bookworm -t longline:local . >/dev/null
size=$(docker image inspect -f '{{.Size}}' longline:local | awk '{printf "%.0f MB", $1/1e6}')
say "image longline:local built in $(( $(date +%s) - t_build )) s, $size"

"${compose[@]}" down -v --remove-orphans >/dev/null 2>&1 || true
"${compose[@]}" up -d
t_up=$(date +%s)
until [ "$(docker inspect -f '{{.State.Health.Status}}' "$("${compose[@]}" ps -q companion)" 2>/dev/null)" = healthy ]; do
  deadline $(( t_up + 180 )) "companion not healthy"
  sleep 2
done
say "stack healthy after $(( $(date +%s) - t_up )) s"
rc=0; env -u LONGLINE_ZENOH_CREDENTIALS longline cmd status --vehicle "$vehicle" --zenoh "$zenoh" --timeout-s 5 >/dev/null 2>&1 || rc=$?
[ "$rc" -eq 3 ] || { say "FAIL: a client without credentials got exit $rc, not 3 (refused)"; exit 1; }
rc=0; longline cmd start --vehicle "$vehicle" --zenoh "$zenoh" --zenoh-credentials "$zdir/observer.cred" --timeout-s 5 >/dev/null 2>&1 || rc=$?
[ "$rc" -eq 1 ] || { say "FAIL: an observer's start got exit $rc, not 1 (refused)"; exit 1; }
say "security ok: no credentials refused (exit 3), an observer's start refused (exit 1)"

status() { longline cmd status --vehicle "$vehicle" --zenoh "$zenoh" --timeout-s 5 2>/dev/null || true; }
longline mission upload mission/examples/paper-mass.yaml --vehicle "$vehicle" --zenoh "$zenoh"
longline cmd start --vehicle "$vehicle" --zenoh "$zenoh"
t_fly=$(date +%s)
# a long-running companion writes one folder per flight under --out (/data/flight/<UTC>-<mission>/)
newest='f=$(ls -d /data/flight/*/ 2>/dev/null | sort | tail -1); test -n "$f" && test -s "${f}summary.json"'
until "${compose[@]}" exec -T companion sh -c "$newest" 2>/dev/null; do
  deadline $(( t_fly + 240 )) "no landing (summary.json) within 240 s; last status: $(status)"
  sleep 3
done
say "first landing $(( $(date +%s) - t_fly )) s after start ($(( $(date +%s) - t_up )) s after up)"
"${compose[@]}" exec -T companion sh -c 'cat "$(ls -d /data/flight/*/ | sort | tail -1)summary.json"' > /tmp/longline-smoke-summary.json
python3 - /tmp/longline-smoke-summary.json <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
assert s["stable"] and s["final_location"] == 8, s
assert s["landing_error_m"] < 0.02, s["landing_error_m"]
assert all(x is not None and x < 3.0 for x in s["mass_settle_s"]), s["mass_settle_s"]
print(f"summary ok: landing error {s['landing_error_m']*1000:.2f} mm, settle {s['mass_settle_s']}")
PY

# failure case: the companion loses its network mid-flight; the plant's failsafe lands
until status | grep -q "phase=idle"; do deadline $(( t_fly + 300 )) "companion not idle"; sleep 2; done
# the way back: from the landing point (x = 10 m) to the start
back=$(mktemp --suffix=.yaml)
sed -e 's/^name: paper-mass/name: paper-mass-back/' \
    -e 's/^start: .*/start: {x_m: 10.0, y_m: 0.0, z_m: 0.0}/' \
    -e 's/^landing_point: .*/landing_point: {x_m: 0.0, y_m: 0.0, z_m: 0.0}/' \
    -e '/^events:/,$d' mission/examples/paper-mass.yaml > "$back"
# (no drop on the way back: the failsafe flight below must release nothing. With the drop kept,
# a lockstep flight could reach it before the disconnect and the check raced)
longline mission upload "$back" --vehicle "$vehicle" --zenoh "$zenoh"
longline cmd start --vehicle "$vehicle" --zenoh "$zenoh"
t2=$(date +%s)
until status | grep -Eq "phase=flying .*location=[2-5]"; do deadline $(( t2 + 60 )) "second flight did not lift off"; sleep 1; done
docker network disconnect "${project}_default" "$("${compose[@]}" ps -q companion)"
say "companion disconnected in flight"
until "${compose[@]}" logs --no-color plant 2>/dev/null | grep -q "disarmed after landing.*" && \
      [ "$("${compose[@]}" logs --no-color plant | grep -c 'disarmed after landing')" -ge 2 ]; do
  deadline $(( t2 + 120 )) "plant failsafe did not land"
  sleep 2
done
log=$("${compose[@]}" logs --no-color plant)
echo "$log" | grep -q "failsafe: offboard lost" || { say "FAIL: no failsafe in the plant log"; exit 1; }
[ "$(echo "$log" | grep -c 'released')" -eq 1 ] || { say "FAIL: the load was released in the failsafe flight"; exit 1; }
say "failsafe landed the vehicle with the load attached $(( $(date +%s) - t2 )) s after start"

# profile "ardupilot": ArduCopter SITL (mounted read-only) instead of the plant, where the binary is
export ARDUPILOT_DIR=${ARDUPILOT_DIR:-$(cd "$here/.." && pwd)/shared/autopilots/ardupilot}
if [ -x "$ARDUPILOT_DIR/arducopter" ] && [ "${SMOKE_SKIP_ARDUPILOT:-0}" != 1 ]; then
  "${compose[@]}" stop companion plant >/dev/null 2>&1 || true
  export AP_SPEEDUP=${AP_SPEEDUP:-2}  # as tests/processes/test_ardupilot_sitl.py: at 4 on 2 cores the loop starved
  "${compose[@]}" --profile ardupilot up -d router arducopter companion-ardupilot
  t3=$(date +%s)
  until "${compose[@]}" --profile ardupilot run --rm --no-deps --entrypoint test companion-ardupilot \
        -s /data/flight-ardupilot/summary.json >/dev/null 2>&1; do
    deadline $(( t3 + 420 )) "ardupilot profile: no summary.json within 420 s; companion log: $("${compose[@]}" --profile ardupilot logs --no-color --tail 20 companion-ardupilot 2>&1)"
    sleep 5
  done
  "${compose[@]}" --profile ardupilot run --rm --no-deps --entrypoint cat companion-ardupilot \
      /data/flight-ardupilot/summary.json > /tmp/longline-smoke-ardupilot.json
  python3 - /tmp/longline-smoke-ardupilot.json <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
ap = s.get("ardupilot", {})
assert s["status"] == "completed", (s["status"], ap.get("statustexts"))
print(f"ardupilot summary ok: payload {ap.get('final_payload_error_m'):.3f} m from the landing point, "
      f"quad {ap.get('final_quad_from_payload_m'):.2f} m beside it, armed at {ap.get('armed_at_vehicle_s')} s")
PY
  say "ardupilot profile flew the slung-payload mission in $(( $(date +%s) - t3 )) s"
else
  if [ "${SMOKE_SKIP_ARDUPILOT:-0}" = 1 ]; then
    say "ardupilot profile skipped: SMOKE_SKIP_ARDUPILOT=1"
  else
    say "ardupilot profile skipped: no arducopter in $ARDUPILOT_DIR"
  fi
fi
say "PASS"
