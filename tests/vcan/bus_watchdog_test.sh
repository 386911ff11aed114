#!/usr/bin/env bash
# Runs INSIDE the vcan harness (ctest vcan_bus_watchdog; one boot for everything).
# The box and both device simulators on vcan0/vcan1 (the route's profile), recorded:
#   1. a node absent in IDLE blocks engage without latching a fault: the slave,
#      then the master, stopped; console engage -> REFUSED_*_ABSENT, IDLE, no fault;
#   2. SIGKILL the slave simulator while ACTIVE (T) -> FAULT SLAVE_TIMEOUT; every
#      MASTER_CMD and SLAVE_CMD from the fault cycle on is safe (Enable = 0, zero
#      wrench); the slave restarted, reset through OPERATOR_CMD -> IDLE;
#   3. the same with the master (U) -> MASTER_TIMEOUT;
#   4. SIGSTOP the box while ACTIVE (C): both simulators go safe (Enabled = 0 in
#      their states) within their node watchdog and keep sending at their
#      period; SIGCONT: the box's first cause is LOOP_OVERRUN (the stall, not the
#      frames queued meanwhile: CONTROL_SPEC 7); SIGTERM: the box exits 0.
# tests/vcan/bus_check.py watchdog judges the capture in box cycles: detection =
# FaultCycle minus the cycle that read the node's last state (the first command
# the box sent after that state appeared on the bus), within
# [timeout, timeout + 2] cycles (missed deadlines accounted), and the node side
# in the node's own frames (at most ceil(watchdog / period) + 2 still enabled).
set -uo pipefail
BUS_NAME=bus_watchdog_test
. "$(dirname "$0")/../../host_tools/vcan/buslib.sh"
bus_init "${TMPDIR:-/tmp}/cutbox-vcan-tests"
trap 'bus_stop_all; [[ ${keep:-0} == 1 ]] || rm -rf "$BUS_DIR"' EXIT
t0=$(date +%s.%N)
events=$BUS_DIR/events
ev() { printf '%s %s\n' "$1" "$2" >>"$events"; }
now() { date +%s.%N; }  # CLOCK_REALTIME, the clock of the log's timestamps
params=$BUS_PARAMS_SRC
BUS_PERIOD_US=$(bus_param_of "$params" loop.period_us)  # what the box runs on
failed=0
fail() { failed=1; bus_log "FAIL: $*"; }
bus_log "route $BUS_ROUTE, period $BUS_PERIOD_US us, parameters $params"

sim_args=(--params "$params")
start_node() { # master|slave
  local ifn=$([[ $1 == master ]] && echo vcan0 || echo vcan1)
  bus_start "$1" "$BUS_BIN/cutbox-sim" --role "$1" --if "$ifn" --priority "$BUS_SIM_PRIO" --shape hold "${sim_args[@]}"
}
wait_absent() { # bit
  local s
  for _ in $(seq 60); do
    s=$(bus_status_json vcan0 10)
    [[ -n $s ]] && (( ($(bus_field "$s" absent_mask) & $1) != 0 )) && return 0
    sleep 0.5
  done
  return 1
}
reset_until_idle() { # node
  local s
  for _ in $(seq 10); do
    s=$(bus_console --if vcan0 reset --json --wait-state IDLE --timeout 5 2>/dev/null) && { ev "reset_$1" "$s"; return 0; }
    sleep 0.5
  done
  [[ -n $s ]] || s='{}'
  ev "reset_$1" "$s"
  return 1
}

bus_start rec "$BUS_BIN/cutbox-record" --if vcan0,vcan1 -o "$BUS_DIR/bus.log"
bus_start_box --image "$BUS_IMAGE"  # the route's image: $params compiled by the build
start_node master
start_node slave
bus_wait_present
node_wd=$(sed -n 's/.*node watchdog \([0-9]*\) ms.*/\1/p' "$BUS_DIR/master.out")
timeout_ms=$(bus_param_of "$params" watchdog.slave_timeout_ms)
bus_log "box timeout $timeout_ms ms, node watchdog $node_wd ms"

# 1. absent in IDLE
for node in slave master; do
  bit=$([[ $node == master ]] && echo 1 || echo 2)
  bus_stop "$node"
  wait_absent "$bit" || fail "the box never reported the stopped $node ABSENT"
  ev "absent_$node" "$(bus_console --if vcan0 engage --mode T --json --timeout 10)"
  start_node "$node"
  bus_wait_present
done

# 2, 3. a node killed while ACTIVE
for node in slave master; do
  mode=$([[ $node == slave ]] && echo T || echo U)
  bus_console --if vcan0 engage --mode "$mode" --wait-state ACTIVE --timeout 60 >/dev/null || fail "$mode not ACTIVE"
  sleep 1
  ev "kill_${node}_us" "$(now)"
  bus_stop "$node" KILL
  bus_console --if vcan0 status --wait-state FAULT --timeout 60 || fail "no FAULT after killing the $node"
  sleep 1
  start_node "$node"
  sleep 2
  ev "reset_${node}_us" "$(now)"
  reset_until_idle "$node" || fail "no reset to IDLE after the $node came back"
  bus_wait_present
done

# 4. the box stopped while ACTIVE
bus_console --if vcan0 engage --mode C --wait-state ACTIVE --timeout 60 >/dev/null || fail "C not ACTIVE"
sleep 1
ev stop_box_us "$(now)"
kill -STOP "$BUS_PID_box"
sleep "$(awk -v w="$node_wd" 'BEGIN { s = 3 * w / 1000; print (s < 2 ? 2 : s) }')"
ev cont_box_us "$(now)"
kill -CONT "$BUS_PID_box"
sleep 1
bus_stop box; rc=$?
ev box_exit "$rc"
[[ $rc == 0 ]] || fail "the box exited $rc on SIGTERM after SIGSTOP/SIGCONT"
bus_stop master; bus_stop slave; bus_stop rec
grep -h "stopped" "$BUS_DIR"/master.out "$BUS_DIR"/slave.out | sed 's/^/  /'
/usr/bin/python3 "$BUS_ROOT/tests/vcan/bus_check.py" watchdog "$BUS_DIR/bus.log" --period-us "$BUS_PERIOD_US" \
  --timeout-ms "$timeout_ms" --node-watchdog-ms "$node_wd" --events "$events" || failed=1
bus_log "measure: wall time $(awk -v a="$t0" -v b="$(date +%s.%N)" 'BEGIN { printf "%.1f", b - a }') s (inside the harness)"
if [[ $failed != 0 ]]; then
  keep=1
  bus_log "FAIL; run directory kept: $BUS_DIR"
  exit 1
fi
bus_log "all passed"
