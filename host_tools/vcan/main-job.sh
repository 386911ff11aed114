#!/usr/bin/env bash
# The main job on the bus. Runs INSIDE the vcan harness:
#
#   host_tools/with-vcan -- host_tools/vcan/main-job.sh [--shape hold|line|bend|slant|index] [--out DIR]
#   host_tools/vcan/main-job.sh --master-if can0 --slave-if can1 [...]   (a bench: two CAN FD
#       controllers, as root; the box runs as a cell on the default image, no --emulator)
#   host_tools/vcan/main-job.sh --help | --version      (no harness needed)
#
# 1. flashes the image for the route into a fresh A/B store (emulator.cbp under
#    user-mode-linux, default.cbp on native vcan: CUTBOX_VCAN_ROUTE);
# 2. records vcan0 and vcan1 (cutbox-record, candump -L format);
# 3. starts the box (cutbox --emulator --store S: vcan links, checked by the
#    daemon; the emulator image boots only so) and, once it reports on the bus, both
#    device simulators (cutbox-sim: master on vcan0 with a scripted operator,
#    slave on vcan1 with the clay), on the same store;
# 4. tares the slave's force sensing (cutbox-console tare: the slave simulator
#    carries a bias of 0.8, -0.4, 0.3 N in the tool frame, as a joint-torque
#    estimate would; without the tare the operator would feel it), then for T,
#    U and C in turn: cutbox-console engage (waits for ACTIVE), lets the
#    operator's cut run (the master starts its shape when the box reports
#    ACTIVE), disengage (waits for IDLE); then once more in U with the index
#    shape: a cut three times the handle's reach, with two clutches in the clay
#    and two on the way back (CONTROL_SPEC 8), on the expert constraint profile
#    (cutbox-console profile expert: softer walls; CONTROL_SPEC 8);
# 5. stops everything with SIGTERM (the box first: its last commands are safe);
# 6. prints per mode, from the log (host_tools/vcan/busrun.py): box cycles,
#    frames per message, E2E errors, missed deadlines, input ages, max lateral
#    force, the cut and the clutches (with the slave's travel during each);
#    then the simulators' and the box's own counters, and the
#    path of the log, which is kept.
# BUILD: CUTBOX_BUILD_DIR (default build/release). Exit 0 when every engagement
# went ACTIVE and back to IDLE without a fault, the index cut clutched 4
# times on profile 2 (expert), else 1.
set -uo pipefail
BUS_NAME=main-job
. "$(dirname "$0")/buslib.sh"

prog=main-job.sh
usage_lines="usage: main-job.sh [--shape hold|line|bend|slant|index] [--out DIR] [--master-if IF] [--slave-if IF] [--monitor-log FILE]"
# The command-line conventions of every cutbox tool (rtos_shim/command_line.h),
# judged before anything needs the harness: --help: the usage and the comment
# above on stdout, exit 0; --version: the commit and the parameter schema,
# exit 0; a usage error: what is wrong and the usage on stderr, exit 2.
show_help() {
  echo "$usage_lines"
  echo
  echo "Options (--opt value or --opt=value):"
  echo "  --shape S  the master's operator shape for T, U and C, cutbox-sim --shape: hold, line (default),"
  echo "             bend, slant or index (the fourth engagement is always U with index)"
  echo "  --out DIR  parent of the run directory (default \$CUTBOX_BUILD_DIR/main-job, build/release/main-job)"
  echo "  --master-if IF, --slave-if IF  the buses (default vcan0, vcan1; two CAN FD controllers: a bench)"
  echo "  --monitor-log FILE  BOX_TRACE on (on vcan2, its own interface, where the harness can make it; else on"
  echo "             the master bus) and the recording written into FILE as it goes (cutbox-record --follow),"
  echo "             for cutbox-monitor --follow FILE (host_tools/run-main --monitor starts it on the host)"
  echo "  -h, --help this help; --version: the version (git commit, parameter schema)"
  echo
  sed -n '2,/^set -/{/^#/{s/^# \{0,1\}//;p}}' "${BASH_SOURCE[0]}"
  exit 0
}
show_version() { exec /usr/bin/python3 "$(dirname "$0")/../support/cutbox_version.py" "$prog"; }
usage_error() { printf "%s: %s\n%s\nTry '%s --help'.\n" "$prog" "$1" "$usage_lines" "$prog" >&2; exit 2; }

monitor_log=""
shape=line  # slant: T mode cuts sideways into the clay and faults OUTPUT_LIMIT (see the closing note of 2026-12-13)
out=""
while [[ $# -gt 0 ]]; do
  case $1 in
    --shape) [[ $# -ge 2 ]] || usage_error "--shape needs a value"; shape=$2; shift 2 ;;
    --shape=*) shape=${1#*=}; shift ;;
    --out) [[ $# -ge 2 && -n $2 ]] || usage_error "--out needs a directory"; out=$2; shift 2 ;;
    --out=*) out=${1#*=}; [[ -n $out ]] || usage_error "--out needs a directory"; shift ;;
    --monitor-log) [[ $# -ge 2 && -n $2 ]] || usage_error "--monitor-log needs a file"; monitor_log=$2; shift 2 ;;
    --monitor-log=*) monitor_log=${1#*=}; [[ -n $monitor_log ]] || usage_error "--monitor-log needs a file"; shift ;;
    --master-if | --slave-if)
      [[ $# -ge 2 && -n $2 ]] || usage_error "$1 needs an interface name"
      [[ $1 == --master-if ]] && BUS_MASTER_IF=$2 || BUS_SLAVE_IF=$2; shift 2 ;;
    --master-if=*) BUS_MASTER_IF=${1#*=}; [[ -n $BUS_MASTER_IF ]] || usage_error "--master-if needs an interface name"; shift ;;
    --slave-if=*) BUS_SLAVE_IF=${1#*=}; [[ -n $BUS_SLAVE_IF ]] || usage_error "--slave-if needs an interface name"; shift ;;
    -h | --help) show_help ;;
    --version) show_version ;;
    -*) usage_error "unknown option '$1'" ;;
    *) usage_error "unexpected argument '$1'" ;;
  esac
done
case $shape in
  hold | line | bend | slant | index) ;;
  *) usage_error "--shape wants hold, line, bend, slant or index, got '$shape'" ;;
esac
bus_init "${out:-${CUTBOX_BUILD_DIR:-$(cd "$(dirname "$0")/../.." && pwd)/build/release}/main-job}"
trap bus_stop_all EXIT
t_start=$(date +%s.%N)

store=$BUS_DIR/params.store
log=$BUS_DIR/bus.log
profile=$([[ $BUS_ROUTE == uml ]] && echo "emulator profile, $BUS_PERIOD_US us period" || echo "default parameters, $BUS_PERIOD_US us period")
bus_log "route $BUS_ROUTE: $profile ($(basename "$BUS_IMAGE")); run directory $BUS_DIR"
image=$BUS_IMAGE
rec_ifs=$BUS_MASTER_IF,$BUS_SLAVE_IF
box_args=()
rec_args=()
if [[ -n $monitor_log ]]; then
  # The monitor's plots need BOX_TRACE: the route's image with trace.enable, the
  # trace on an interface of its own where the harness lets us make one.
  bus_params_with "$BUS_DIR/monitor.toml" "[trace]\nenable = true"
  image=$BUS_DIR/monitor.cbp
  "$BUS_BIN/cutbox-param" compile "$BUS_DIR/monitor.toml" -o "$image" >/dev/null || bus_die "compiling the trace image failed"
  if [[ $BUS_ROUTE == uml ]] && ip link add dev vcan2 type vcan 2>/dev/null && ip link set vcan2 mtu 72 up; then
    box_args=(--trace-if vcan2)
    rec_ifs=$rec_ifs,vcan2
    bus_log "monitor: BOX_TRACE on vcan2 (its own interface)"
  else
    bus_log "monitor: BOX_TRACE on the master bus (no interface of its own here)"
  fi
  log=$monitor_log
  rec_args=(--follow)
fi
"$BUS_BIN/cutbox-param" flash "$image" --store "$store" || bus_die "flashing $image failed"

bus_start rec "$BUS_BIN/cutbox-record" "${rec_args[@]}" --if "$rec_ifs" -o "$log"
bus_start_box --store "$store" "${box_args[@]}"
BUS_MASTER_ARGS="--shape $shape,$shape,$shape,index" BUS_SLAVE_ARGS="--force-bias 0.8,-0.4,0.3,0" \
  bus_start_sims --store "$store"
bus_log "box and both simulators up; shapes: $shape for T, U and C, then index in U"

# The seconds the master printed for its k-th shape (it starts it at ACTIVE).
shape_seconds() {
  local k=$1 d="" _
  for _ in $(seq 100); do
    d=$(sed -n "s/^cutbox-sim: master: .* shape [a-z]* #$k started (\([0-9.]*\) s)$/\1/p" "$BUS_DIR/master.out" | tail -1)
    [[ -n $d ]] && break
    sleep 0.1
  done
  echo "${d:-10}"
}

failed=0
bus_log "tare (the slave's sensor carries a bias of 0.8, -0.4, 0.3 N)"
if ! bus_console --if "$BUS_MASTER_IF" tare --timeout 10; then
  failed=1
  bus_log "the tare failed: the cuts run with the bias fed back"
fi
k=0
for mode in T U C U; do
  k=$((k + 1))
  if [[ $k == 4 ]]; then
    # The index cut on the expert constraint profile (CONTROL_SPEC 8), chosen
    # by name as the box's image names it; the box reports the index.
    bus_log "profile expert (by name, from $(basename "$BUS_IMAGE"))"
    if ! bus_console --if "$BUS_MASTER_IF" profile expert --image "$BUS_IMAGE" --timeout 10; then
      failed=1
      bus_log "selecting the expert profile failed: the index cut runs on profile 0"
    fi
  fi
  bus_log "mode $mode: engage"
  if ! bus_console --if "$BUS_MASTER_IF" engage --mode "$mode" --wait-state ACTIVE --timeout 60; then
    failed=1
    bus_log "mode $mode did not reach ACTIVE; resetting for the next mode"
    bus_console --if "$BUS_MASTER_IF" reset --timeout 10 || true
    continue
  fi
  cut_s=$(shape_seconds "$k")
  bus_log "mode $mode: shape #$k runs $cut_s s"
  sleep "$(awk -v s="$cut_s" 'BEGIN { print s + 0.5 }')"
  bus_log "mode $mode: disengage"
  if ! bus_console --if "$BUS_MASTER_IF" disengage --wait-state IDLE --timeout 30; then
    failed=1
    bus_console --if "$BUS_MASTER_IF" reset --timeout 10 || true
  fi
done

bus_log "stopping (SIGTERM: box, simulators, recorder)"
bus_stop box || { failed=1; bus_log "the box exited with $?"; }
bus_stop master || failed=1
bus_stop slave || failed=1
bus_stop rec || failed=1
wall=$(awk -v a="$t_start" -v b="$(date +%s.%N)" 'BEGIN { printf "%.1f", b - a }')

echo
echo "== main job on the bus: route $BUS_ROUTE, $profile; box, master and slave simulators on $BUS_MASTER_IF/$BUS_SLAVE_IF; ${wall} s"
/usr/bin/python3 "$BUS_ROOT/host_tools/vcan/busrun.py" "$log" --period-us "$BUS_PERIOD_US" --json "$BUS_DIR/report.json" \
  || failed=1
/usr/bin/python3 - "$BUS_DIR/report.json" <<'EOF' || failed=1
import json, sys
r = json.load(open(sys.argv[1]))
modes = [e["mode"] for e in r["engagements"] if e["cycles"] > 0 and e["end_state"] == "IDLE" and e["end_fault"] == 0]
bad = [e for e in r["engagements"] if e["end_fault"] != 0 or e["cycles"] == 0]
if modes != ["T", "U", "C", "U"] or bad:
    print(f"main-job: FAIL: engagements that completed cleanly: {modes} (want T, U, C, U)", file=sys.stderr)
    sys.exit(1)
profiles = [e.get("profile") for e in r["engagements"]]
if profiles != [0, 0, 0, 2]:
    print(f"main-job: FAIL: constraint profiles per engagement {profiles} (want 0, 0, 0 and expert, 2)", file=sys.stderr)
    sys.exit(1)
clutches = r["engagements"][-1]["clutches"]
if len(clutches) != 4:
    print(f"main-job: FAIL: the index cut clutched {len(clutches)} times (want 4)", file=sys.stderr)
    sys.exit(1)
EOF
echo "simulators and box (their own counters at exit):"
grep -h "stopped" "$BUS_DIR/master.out" "$BUS_DIR/slave.out" | sed 's/^/  /'
grep -h "^cutbox: \(session\|stopped\|wake-up\|compute\|box \)" "$BUS_DIR/box.out" | sed 's/^/  /'
grep -h "frames," "$BUS_DIR/rec.out" | sed 's/^/  /'
echo "candump log (kept): $log"
exit $failed
