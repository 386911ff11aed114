#!/usr/bin/env bash
# The bus side of vcan_monitor: runs INSIDE the vcan harness, started by
# tests/vcan/monitor_test.py (on the host, where the monitor and the browser
# run), and steps through the session the host asks for, one file at a time in
# DIR (the host's /tmp is the guest's: hostfs):
#
#   the box on the route's profile with BOX_TRACE on (on vcan2, its own
#   interface, where the guest can make one; else on the master bus), both
#   simulators, and cutbox-record --follow writing DIR/bus.log as frames come;
#   stage.ready                      -> waits for go.engage
#   engage U (cutbox-console)        -> stage.active, waits for go.kill
#   the slave simulator killed (SIGKILL), FAULT awaited -> stage.fault
#   then, in the guest, the monitor live on the interfaces with requests on
#   (tests/vcan/monitor_requests.py: its web API's checks, reset and engage
#   through the page's endpoint, its CPU use, the box's missed deadlines with
#   and without it) -> stage.requests, waits for go.done, stops everything.
#
# A stage file holds one line for the host; a failure writes stage.failed.
set -uo pipefail
BUS_NAME=monitor_guest
. "$(dirname "$0")/../../host_tools/vcan/buslib.sh"
D=${1:?usage: monitor_guest.sh DIR}
bus_init "$D/runs"
trap 'bus_stop_all' EXIT
fail() { echo "$*" > "$D/stage.failed"; bus_die "$*"; }
stage() { echo "${2:-}" > "$D/stage.$1.tmp" && mv "$D/stage.$1.tmp" "$D/stage.$1"; bus_log "stage $1 ${2:-}"; }
# wait_go NAME SECONDS: waits for the host's go.NAME; meanwhile a go.resetK from
# the host (its page showed FAULT LOOP_OVERRUN: a loaded host) resets the box
# and answers stage.resetK.
wait_go() {
  local i k
  for ((i = 0; i < $2 * 10; i++)); do
    [[ -e $D/go.$1 ]] && return 0
    for k in 1 2 3; do
      if [[ -e $D/go.reset$k && ! -e $D/stage.reset$k ]]; then
        bus_console --if vcan0 reset --wait-state IDLE --timeout 60 > /dev/null
        stage "reset$k" "$(bus_field "$(bus_status_json vcan0)" state)"
      fi
    done
    sleep 0.1
  done
  fail "no go.$1 from the host after $2 s"
}

trace_if=""
if [[ $BUS_ROUTE == uml ]] && ip link add dev vcan2 type vcan 2>/dev/null && ip link set vcan2 mtu 72 up; then
  trace_if=vcan2
fi
params=$D/params.toml
bus_params_with "$params" "[trace]\nenable = true"
image=$D/trace.cbp
"$BUS_BIN/cutbox-param" compile "$params" -o "$image" >/dev/null || fail "cutbox-param compile $params"
bus_start rec "$BUS_BIN/cutbox-record" --follow --if "vcan0,vcan1${trace_if:+,$trace_if}" -o "$D/bus.log"
bus_start_box --image "$image" ${trace_if:+--trace-if "$trace_if"}
bus_start_sims --image "$image"
stage ready "period_us=$BUS_PERIOD_US trace_if=${trace_if:-vcan0} route=$BUS_ROUTE"

wait_go engage 600
# On a loaded host the guest can miss enough deadlines that the box latches
# LOOP_OVERRUN (its own safe reaction; the host side measures the deadlines
# with and without the monitor): then reset and engage again, at most 3 times.
engaged=0
for attempt in 1 2 3; do
  if bus_console --if vcan0 engage --mode U --wait-state ACTIVE --timeout 60 --json > "$D/engage.json"; then
    engaged=1
    break
  fi
  bus_log "engage $attempt did not reach ACTIVE: $(bus_field "$(cat "$D/engage.json")" fault); reset"
  bus_console --if vcan0 reset --wait-state IDLE --timeout 60 > /dev/null
done
[[ $engaged == 1 ]] || fail "engage U did not reach ACTIVE in 3 attempts: $(cat "$D/engage.json")"
stage active "attempts=$attempt"

wait_go kill 600
bus_stop slave KILL
bus_console --if vcan0 status --wait-state FAULT --timeout 60 --json > "$D/fault.json" ||
  fail "no FAULT after the slave was killed: $(cat "$D/fault.json")"
stage fault "$(bus_field "$(cat "$D/fault.json")" fault)"

# The monitor inside the guest, live on SocketCAN, with requests on.
bus_start slave "$BUS_BIN/cutbox-sim" --role slave --if "$BUS_SLAVE_IF" --priority "$BUS_SIM_PRIO" \
  --stats-json "$BUS_DIR/slave2.json" --image "$image"
/usr/bin/python3 "$(dirname "$0")/monitor_requests.py" --bin "$BUS_BIN" --dir "$D" \
  --ifaces "vcan0,vcan1${trace_if:+,$trace_if}" --period-us "$BUS_PERIOD_US" > "$D/requests.out" 2>&1
rc=$?
cat "$D/requests.out"
[[ $rc == 0 ]] || fail "monitor_requests.py failed (exit $rc)"
stage requests

wait_go done 600
bus_stop rec
bus_stop box || fail "the box did not exit 0 on SIGTERM"
stage done
