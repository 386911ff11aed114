#!/usr/bin/env bash
# Runs INSIDE the vcan harness (ctest vcan_bus_engage; one boot for everything):
#   the box (cutbox) and both device simulators (cutbox-sim) on vcan0/vcan1, on
#   the route's profile (emulator profile under user-mode-linux, defaults
#   natively) plus trace.enable; cutbox-record captures both buses;
#   cutbox-console engages T, U and C in turn (OPERATOR_CMD, --wait-state
#   ACTIVE), the master's operator cuts a 3 cm line, then disengages (IDLE).
# Then tests/vcan/bus_check.py engage checks the capture: every engagement
# reached ACTIVE and came back through DISENGAGED; one command per box cycle and
# an answer to each; control frames at the profile's rate (frames/s within 20 %
# of 1e6/period); every frame intact, CAN FD with BRS; the log decoded with
# python3-canmatrix and config/cutbox.dbc, MASTER_CMD's wrench equal to
# BOX_TRACE's FmX/FmY/FmZ/MmZ of the same Cycle within quantization; the
# console's Seq/counter discipline. Prints the measured rates and input ages.
set -uo pipefail
BUS_NAME=bus_engage_test
. "$(dirname "$0")/../../host_tools/vcan/buslib.sh"
bus_init "${TMPDIR:-/tmp}/cutbox-vcan-tests"
trap 'bus_stop_all; [[ ${keep:-0} == 1 ]] || rm -rf "$BUS_DIR"' EXIT
t0=$(date +%s.%N)
params=$BUS_DIR/params.toml
bus_params_with "$params" '[trace]\nenable = true\ndecimation = 1'
BUS_PERIOD_US=$(bus_param_of "$params" loop.period_us)  # what the box runs on
bus_log "route $BUS_ROUTE, period $BUS_PERIOD_US us, parameters $params ($(basename "$BUS_PARAMS_SRC") + trace)"

bus_start rec "$BUS_BIN/cutbox-record" --if vcan0,vcan1 -o "$BUS_DIR/bus.log"
image=$BUS_DIR/params.cbp  # the daemon boots from an image: the source above, compiled
"$BUS_BIN/cutbox-param" compile "$params" -o "$image" >/dev/null || bus_die "cutbox-param compile $params failed"
bus_start_box --image "$image"
BUS_MASTER_ARGS="--shape line --length-mm 30" bus_start_sims --params "$params"
cut_s=$(sed -n 's/.*shape [a-z]* (\([0-9.]*\) s per engage).*/\1/p' "$BUS_DIR/master.out")
failed=0
for mode in T U C; do
  bus_console --if vcan0 engage --mode "$mode" --wait-state ACTIVE --timeout 60 || { failed=1; bus_log "FAIL: $mode not ACTIVE"; }
  sleep "$(awk -v s="${cut_s:-6}" 'BEGIN { print s + 0.3 }')"
  bus_console --if vcan0 disengage --wait-state IDLE --timeout 30 || { failed=1; bus_log "FAIL: $mode not back to IDLE"; }
done
bus_stop box || { failed=1; bus_log "FAIL: the box did not exit 0 on SIGTERM"; }
bus_stop master; bus_stop slave; bus_stop rec
grep -h "stopped" "$BUS_DIR/master.out" "$BUS_DIR/slave.out" | sed 's/^/  /'
/usr/bin/python3 "$BUS_ROOT/tests/vcan/bus_check.py" engage "$BUS_DIR/bus.log" --period-us "$BUS_PERIOD_US" || failed=1
bus_log "measure: wall time $(awk -v a="$t0" -v b="$(date +%s.%N)" 'BEGIN { printf "%.1f", b - a }') s (inside the harness)"
if [[ $failed != 0 ]]; then
  keep=1
  bus_log "FAIL; run directory kept: $BUS_DIR"
  tail -5 "$BUS_DIR/box.out" >&2
  exit 1
fi
bus_log "all passed"
