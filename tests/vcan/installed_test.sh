#!/usr/bin/env bash
# The installed package on the bus (issue 16; ctest vcan_installed):
#
#   tests/vcan/installed_test.sh BUILD_DIR
#
# Outside the harness it stages BUILD_DIR into a scratch root
# (host_tools/package/stage: cmake --install --strip, the example gateway built
# against the installed CMake package), then runs itself inside the vcan
# harness, where:
#   1. the main job runs through the installed daemon, tools and images
#      (CUTBOX_BIN_DIR=ROOT/usr/bin, CUTBOX_IMAGE_DIR=ROOT/usr/share/cutbox/config),
#      with the hold shape; it passes as the main job does (exit 0);
#   2. the installed cutbox-conformance holds the example gateway
#      (examples/gateway, a toy device on the node kit) to the device contract
#      as a slave on vcan1 and as a master on vcan0: exit 0, every check PASS.
set -uo pipefail
src=$(cd "$(dirname "$0")/../.." && pwd)
if [[ -z ${CUTBOX_VCAN_ROUTE:-} ]]; then
  [[ $# -eq 1 ]] || { echo "usage: tests/vcan/installed_test.sh BUILD_DIR" >&2; exit 2; }
  root=$1/package-test/vcan-root
  "$src/host_tools/package/stage" "$1" "$root" || exit 1
  exec "$src/host_tools/with-vcan" -- "$0" "$root"
fi
root=$1
usr=$root/usr
images=$usr/share/cutbox/config
log() { echo "installed_test: $*"; }
failed=0
t0=$(date +%s.%N)

log "1. the main job through $usr/bin (route $CUTBOX_VCAN_ROUTE)"
if CUTBOX_BIN_DIR=$usr/bin CUTBOX_IMAGE_DIR=$images "$src/host_tools/vcan/main-job.sh" --shape hold \
  --out "$root/main-job" >"$root/main-job.out" 2>&1; then
  log "ok: the main job passed on the installed binaries and images"
else
  failed=1
  sed 's/^/    /' "$root/main-job.out" | tail -40
  log "FAIL: the main job on the installed binaries (log: $root/main-job.out)"
fi
grep -E "^main-job: (route|measure)|^== main job" "$root/main-job.out" | sed 's/^/    /'

image=$images/$([[ $CUTBOX_VCAN_ROUTE == uml ]] && echo emulator.cbp || echo default.cbp)
for case in "slave vcan1" "master vcan0"; do
  read -r role ifn <<<"$case"
  log "2. cutbox-conformance --role $role on the example gateway ($ifn, $(basename "$image"))"
  "$root/example/cutbox-example-gateway" --role "$role" --if "$ifn" --image "$image" >"$root/gateway-$role.out" 2>&1 &
  gw=$!
  sleep 0.5
  rc=0
  "$usr/bin/cutbox-conformance" --role "$role" --if "$ifn" --image "$image" --seconds 2 \
    --json "$root/conformance-$role.json" >"$root/conformance-$role.out" 2>&1 || rc=$?
  kill -TERM "$gw" 2>/dev/null
  wait "$gw"
  sed 's/^/    /' "$root/conformance-$role.out"
  sed 's/^/    gateway: /' "$root/gateway-$role.out"
  if [[ $rc == 0 ]] && /usr/bin/python3 -c '
import json, sys
r = json.load(open(sys.argv[1]))
bad = sorted(k for k, v in r["checks"].items() if not v["pass"])
n = len(r["checks"])
print(f"installed_test: measure: {n} checks, failed {bad}")
sys.exit(1 if bad else 0)' "$root/conformance-$role.json"; then
    log "ok: the example gateway conforms as the $role (exit 0, every check PASS)"
  else
    failed=1
    log "FAIL: the example gateway as the $role: cutbox-conformance exit $rc"
  fi
done
log "measure: wall time $(awk -v a="$t0" -v b="$(date +%s.%N)" 'BEGIN { printf "%.1f", b - a }') s (inside the harness)"
[[ $failed == 0 ]] && log "all passed" || log "FAIL"
exit $failed
