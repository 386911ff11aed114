#!/usr/bin/env bash
# Runs INSIDE the vcan harness (ctest vcan_bus_badframes; one boot for everything).
# The box and both device simulators on vcan0/vcan1 (the route's profile),
# recorded; the master simulator is then stopped (ABSENT in IDLE, no fault) so
# that tests/vcan/bus_inject.py owns the MASTER_STATE counter (it keys the
# master link itself with the public TEST key and seals its good frames; a
# wrong MAC is an authentication failure, not a bad frame), and injects with
# cansend: wrong CRC, repeated counter, jumping counter, wrong length, classic
# frame, unknown ID (each counted in BOX_STATUS E2eBadTotal, or not counted
# where the contract says so, and no fault while within e2e.bad_max), then a
# burst of bad-CRC SLAVE_STATE frames (-> SLAVE_E2E, sub-code CRC), then random
# frames on the box's IDs (never a crash). SIGTERM: the box exits 0.
# tests/vcan/bus_check.py badframes judges the recorded steps and the capture.
set -uo pipefail
BUS_NAME=bus_badframes_test
. "$(dirname "$0")/../../host_tools/vcan/buslib.sh"
bus_init "${TMPDIR:-/tmp}/cutbox-vcan-tests"
trap 'bus_stop_all; [[ ${keep:-0} == 1 ]] || rm -rf "$BUS_DIR"' EXIT
t0=$(date +%s.%N)
command -v cansend >/dev/null || bus_die "cansend not found (Debian package can-utils)"
events=$BUS_DIR/events
params=$BUS_PARAMS_SRC
BUS_PERIOD_US=$(bus_param_of "$params" loop.period_us)  # what the box runs on
failed=0
bus_log "route $BUS_ROUTE, period $BUS_PERIOD_US us, parameters $params"

bus_start rec "$BUS_BIN/cutbox-record" --if vcan0,vcan1 -o "$BUS_DIR/bus.log"
bus_start_box --image "$BUS_IMAGE"  # the route's image: $params compiled by the build
BUS_MASTER_ARGS="--shape hold" bus_start_sims --params "$params"
bus_stop master
/usr/bin/python3 "$BUS_ROOT/tests/vcan/bus_inject.py" "$BUS_BIN" "$BUS_DIR/console.state" "$events" "$BUS_PERIOD_US" || failed=1
bus_stop box; rc=$?
printf 'box_exit %s\n' "$rc" >>"$events"
bus_stop slave; bus_stop rec
/usr/bin/python3 "$BUS_ROOT/tests/vcan/bus_check.py" badframes "$BUS_DIR/bus.log" --period-us "$BUS_PERIOD_US" \
  --events "$events" || failed=1
bus_log "measure: wall time $(awk -v a="$t0" -v b="$(date +%s.%N)" 'BEGIN { printf "%.1f", b - a }') s (inside the harness)"
if [[ $failed != 0 ]]; then
  keep=1
  bus_log "FAIL; run directory kept: $BUS_DIR"
  exit 1
fi
bus_log "all passed"
