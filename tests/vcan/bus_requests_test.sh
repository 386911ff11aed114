#!/usr/bin/env bash
# Runs INSIDE the vcan harness (ctest vcan_bus_requests; one boot for everything).
# Frames v2, CONTROL_SPEC 7 "Requests" and "Bus", on real SocketCAN: the box and
# both device simulators on vcan0/vcan1 (the route's profile), recorded;
# tests/vcan/bus_requests.py sends what a console, a replaying attacker or a
# second sender would, and reads the box's reaction on BOX_STATUS, in box cycles:
#   a. OPERATOR_CMD ENGAGE on the slave bus: not taken (IDLE, RxWrongBus +3);
#      the same frames on the console bus engage (the positive control);
#   d. DISENGAGE reusing the engage's Seq while ACTIVE: honoured, Seq unchanged;
#   c. the console's engage frames, captured, replayed within the session (same
#      Seq: not a new request), then after a restart of the daemon (a new
#      Session: REFUSED_SESSION, IDLE);
#   e. a MASTER_CMD (0x100) from cansend: in IDLE engage refused
#      (REFUSED_FOREIGN_SENDER) for block_hold_ms; while ACTIVE
#      FAULT(FOREIGN_SENDER, sub-code 0x100);
#   h. the attacks on authentication (everything runs on the public
#      TEST keys, the console and the recorder say so): a forged ENGAGE (right
#      Session, wrong MAC) is REFUSED_AUTH and never engages; a DISENGAGE with a
#      wrong MAC disengages; forged MASTER_STATE frames racing every real one
#      leave the real ones fresh, block engage (REFUSED_AUTH) in IDLE and are
#      FAULT(MASTER_AUTH) while ACTIVE.
# The recorder checks the MAC of every BOX_STATUS it records (--verify), across
# the daemon's restart (a new Session): none may fail.
set -uo pipefail
BUS_NAME=bus_requests_test
. "$(dirname "$0")/../../host_tools/vcan/buslib.sh"
bus_init "${TMPDIR:-/tmp}/cutbox-vcan-tests"
trap 'bus_stop_all; [[ ${keep:-0} == 1 ]] || rm -rf "$BUS_DIR"' EXIT
t0=$(date +%s.%N)
command -v cansend >/dev/null || bus_die "cansend not found (Debian package can-utils)"
params=$BUS_PARAMS_SRC
BUS_PERIOD_US=$(bus_param_of "$params" loop.period_us)  # what the box runs on
hold_ms=$(bus_param_of "$params" engage.block_hold_ms)
window=$(bus_param_of "$params" e2e.window)
failed=0
bus_log "route $BUS_ROUTE, period $BUS_PERIOD_US us, block_hold_ms $hold_ms, parameters $params"

bus_start rec "$BUS_BIN/cutbox-record" --if vcan0,vcan1 -o "$BUS_DIR/bus.log" --verify --keys "$BUS_ROOT/config/test.keys"
bus_start_box --image "$BUS_IMAGE"  # the route's image: $params compiled by the build
BUS_MASTER_ARGS="--shape hold" bus_start_sims --params "$params"
/usr/bin/python3 "$BUS_ROOT/tests/vcan/bus_requests.py" session "$BUS_BIN" "$BUS_DIR" --period-us "$BUS_PERIOD_US" \
  --block-hold-ms "$hold_ms" || failed=1
/usr/bin/python3 "$BUS_ROOT/tests/vcan/bus_requests.py" auth "$BUS_BIN" "$BUS_DIR" --period-us "$BUS_PERIOD_US" \
  --block-hold-ms "$hold_ms" --auth-window "$window" || failed=1
session1=$(sed -n 's/^cutbox: session \(0x[0-9a-f]*\).*/\1/p' "$BUS_DIR/box.out")
bus_stop box || { failed=1; bus_log "FAIL: the box did not exit 0 on SIGTERM"; }
mv "$BUS_DIR/box.out" "$BUS_DIR/box1.out"
bus_log "the daemon restarted (session $session1 before)"
bus_start_box --image "$BUS_IMAGE"  # the route's image: $params compiled by the build
bus_wait_present
/usr/bin/python3 "$BUS_ROOT/tests/vcan/bus_requests.py" restart "$BUS_BIN" "$BUS_DIR" --period-us "$BUS_PERIOD_US" \
  || failed=1
bus_stop box || { failed=1; bus_log "FAIL: the restarted box did not exit 0 on SIGTERM"; }
bus_stop master; bus_stop slave; bus_stop rec
# The recorder's BOX_STATUS MAC check (one line per interface), across the restart.
for ifn in vcan0 vcan1; do
  line=$(grep "^cutbox-record: $ifn: BOX_STATUS MAC:" "$BUS_DIR/rec.out")
  bus_log "measure: ${line#cutbox-record: }"
  if [[ ! $line =~ \ ([1-9][0-9]*)\ verified,\ 0\ failed ]]; then
    failed=1
    bus_log "FAIL: the recorder's BOX_STATUS MAC check on $ifn: ${line:-no report}"
  fi
done
bus_log "measure: wall time $(awk -v a="$t0" -v b="$(date +%s.%N)" 'BEGIN { printf "%.1f", b - a }') s (inside the harness)"
if [[ $failed != 0 ]]; then
  keep=1
  bus_log "FAIL; run directory kept: $BUS_DIR"
  # Each daemon's end of run: missed deadlines, its last state and fault, the ports.
  grep -H -E '^cutbox: (stopped|box|final|port)' "$BUS_DIR/box1.out" "$BUS_DIR/box.out" >&2
  exit 1
fi
bus_log "all passed"
