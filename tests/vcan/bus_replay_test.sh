#!/usr/bin/env bash
# Runs INSIDE the vcan harness (ctest vcan_bus_replay; one boot for everything).
# Frames v2, CONTROL_SPEC 7 "Echo age", "Bus" and "The enabling chain", on real
# SocketCAN: the box and both device simulators on vcan0/vcan1 (the route's
# profile), recorded; tests/vcan/bus_replay.py, phase by phase (the simulators
# restarted in between), reads the box's reaction on BOX_STATUS in box cycles:
#   b. keyless replay of the master's MASTER_STATE frames recorded with candump
#      (counters continued, CRC recomputed, EchoCycle kept) after the real master
#      was killed: every replayed frame fails its MAC: in IDLE the
#      master goes ABSENT within timeout + 2 and an engage is refused
#      REFUSED_MASTER_ABSENT; in ACTIVE FAULT(MASTER_AUTH) before the timeout;
#   f. a bounded cangen flood of the master bus in IDLE and in ACTIVE, and in
#      IDLE a burst beyond the drain budget sent at once: the slave is never
#      ABSENT nor timed out; what the box reports names the master; the master
#      port reached its budget (rx_budget_hits), the slave port never did;
#   g. the slave's enabling chain opening while ACTIVE (cutbox-sim
#      --chain-open-after-ms): IDLE, ENABLING_CHAIN_OPEN, no fault; engage
#      refused REFUSED_CHAIN_OPEN until SIGUSR1 closes it.
# Then cutbox-replay replays the recording: with the TEST keys the
# replayed box answers every recorded KEY_HELLO as the daemon did (same Nonce,
# Session, MAC), its frames verify under the keys of those handshakes and it
# verifies the recorded states; with another store it keys nothing. (The
# daemon's own frames are not reproduced bit for bit from a vcan recording:
# it stepped on its monotonic clock, the replay on the kernel's receive times,
# and BOX_STATUS carries measured loop latencies; tests/tools/cutbox_trial_test.py
# checks bit-exact replay of a simulated trial, handshake included.)
set -uo pipefail
BUS_NAME=bus_replay_test
. "$(dirname "$0")/../../host_tools/vcan/buslib.sh"
bus_init "${TMPDIR:-/tmp}/cutbox-vcan-tests"
trap 'bus_stop_all; [[ ${keep:-0} == 1 ]] || rm -rf "$BUS_DIR"' EXIT
t0=$(date +%s.%N)
for t in candump cangen; do command -v $t >/dev/null || bus_die "$t not found (Debian package can-utils)"; done
params=$BUS_PARAMS_SRC
BUS_PERIOD_US=$(bus_param_of "$params" loop.period_us)  # what the box runs on
timeout_ms=$(bus_param_of "$params" watchdog.master_timeout_ms)
failed=0
bus_log "route $BUS_ROUTE, period $BUS_PERIOD_US us, master timeout $timeout_ms ms, parameters $params"

start_node() { # master|slave [ARGS...]
  local role=$1 ifn; shift
  ifn=$([[ $role == master ]] && echo vcan0 || echo vcan1)
  bus_start "$role" "$BUS_BIN/cutbox-sim" --role "$role" --if "$ifn" --priority "$BUS_SIM_PRIO" --shape hold \
    --params "$params" "$@"
}
reap() { { bus_stop "$1" KILL; } 2>/dev/null; }  # a node the phase killed itself (no "Killed" notice)
phase() { # NAME [ARGS...]
  /usr/bin/python3 "$BUS_ROOT/tests/vcan/bus_replay.py" "$1" "$BUS_BIN" "$BUS_DIR" --period-us "$BUS_PERIOD_US" \
    --timeout-ms "$timeout_ms" "${@:2}" || failed=1
}

bus_start rec "$BUS_BIN/cutbox-record" --if vcan0,vcan1 -o "$BUS_DIR/bus.log"
bus_start_box --image "$BUS_IMAGE"  # the route's image: $params compiled by the build
start_node master
start_node slave
bus_wait_present

phase idle --master-pid "$BUS_PID_master"
reap master
start_node master
bus_wait_present
phase active --master-pid "$BUS_PID_master"
reap master
start_node master
bus_wait_present
phase flood
bus_stop slave
start_node slave --chain-open-after-ms 1500
bus_wait_present
phase chain --slave-pid "$BUS_PID_slave"

bus_stop box || { failed=1; bus_log "FAIL: the box did not exit 0 on SIGTERM"; }
bus_stop master; bus_stop slave; bus_stop rec
/usr/bin/python3 - "$BUS_DIR/box.json" <<'PY' || failed=1
import json, sys
s = json.load(open(sys.argv[1]))
ports = {p["name"]: p for p in s["ports"]}
hits = s["loop"]["rx_budget_hits"]
m, sl = ports["vcan0"], ports["vcan1"]
print(f"bus_replay_test: measure: master port (vcan0): {m['rx_frames']} frames passed up, drain stopped at the "
      f"{64}-frame budget in {hits[0]} cycles, kernel queue drops {m['rx_kernel_drops']}; slave port (vcan1): "
      f"{sl['rx_frames']} frames, budget reached in {hits[1]} cycles, drops {sl['rx_kernel_drops']}")
ok1 = hits[0] > 0
print(f"bus_replay_test: {'ok' if ok1 else 'FAIL'}: the flood exceeded the master port's budget ({hits[0]} cycles): "
      "the per-port budget was exercised")
ok2 = hits[1] == 0 and sl["rx_kernel_drops"] == 0
print(f"bus_replay_test: {'ok' if ok2 else 'FAIL'}: the slave port never reached its budget nor lost a frame in the "
      "kernel while the master bus was flooded")
sys.exit(0 if ok1 and ok2 else 1)
PY
grep -h "enabling chain" "$BUS_DIR/slave.out" | sed 's/^/  /'
other_keys=$BUS_DIR/other.keys
{ echo "cutbox-keys v1"; for l in master slave console; do
    echo "$l 1 $(od -An -tx1 -N16 /dev/urandom | tr -d ' \n')"; done; } > "$other_keys"
chmod 600 "$other_keys"
"$BUS_BIN/cutbox-replay" "$BUS_DIR/bus.log" --params "$params" --keys "$BUS_ROOT/config/test.keys" \
  > "$BUS_DIR/replayed.log" 2> "$BUS_DIR/replayed.err" || { failed=1; cat "$BUS_DIR/replayed.err" >&2; }
"$BUS_BIN/cutbox-replay" "$BUS_DIR/bus.log" --params "$params" --keys "$other_keys" \
  > "$BUS_DIR/replayed_other.log" 2> "$BUS_DIR/replayed_other.err" || { failed=1; cat "$BUS_DIR/replayed_other.err" >&2; }
if grep -qi "$(sed -n 's/^master 1 //p' "$other_keys")" "$BUS_DIR"/replayed*; then
  failed=1; bus_log "FAIL: a key of the store appears in the replay's output"
fi
/usr/bin/python3 "$BUS_ROOT/tests/vcan/bus_check.py" handshake "$BUS_DIR/bus.log" --period-us "$BUS_PERIOD_US" \
  --replayed "$BUS_DIR/replayed.log" --replayed-other "$BUS_DIR/replayed_other.log" || failed=1
bus_log "measure: wall time $(awk -v a="$t0" -v b="$(date +%s.%N)" 'BEGIN { printf "%.1f", b - a }') s (inside the harness)"
if [[ $failed != 0 ]]; then
  keep=1
  bus_log "FAIL; run directory kept: $BUS_DIR"
  grep -H -E '^cutbox: (stopped|box|final|port)' "$BUS_DIR/box.out" >&2  # missed deadlines, last state and fault
  exit 1
fi
bus_log "all passed"
