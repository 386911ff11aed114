# shellcheck shell=bash
# Helpers for scripts that run the box, the device simulators and the recorder
# on vcan0/vcan1 INSIDE host_tools/with-vcan (the main job, tests/vcan/*.sh).
# Source it, then call bus_init. Every process started here is tracked and
# stopped by bus_stop_all (SIGTERM, then SIGKILL after a grace period), which
# the caller traps on EXIT.
#
# Profile: under user-mode-linux (CUTBOX_VCAN_ROUTE=uml) the emulator profile
# (config/profiles/emulator.toml, compiled to BUILD/config/emulator.cbp), else
# the defaults (default.cbp, 1 kHz). BUS_PARAMS_SRC names the TOML source of
# the same profile, for tests that extend it (e.g. with trace.enable).
#
# Variables after bus_init: BUS_BIN, BUS_BUILD, BUS_ROUTE, BUS_IMAGE,
# BUS_PARAMS_SRC, BUS_PERIOD_US, BUS_DIR (a fresh run directory),
# BUS_SIM_PRIO / BUS_BOX_PRIO (SCHED_FIFO priorities).
#
# Priorities: the simulators run ABOVE the box (85 > 80). On real hardware each
# node is its own machine and the box can never starve it; in one emulated CPU
# (user-mode-linux, 80-200 us per system call) a box busy for a few periods in
# a row would delay the nodes, which then answer the queued commands all at
# once: more than 8 states in one box cycle is "babbling" (*_E2E, sub-code 5).
# With the nodes above it, the box is the one that is late, which its profile
# tolerates (missed deadlines, 400 ms timeouts). Recorder and console stay
# SCHED_OTHER (the recorder's 8 MiB socket buffers ride out the waits).

# bus_param_of IMAGE|SOURCE KEY: one parameter's value as cutbox-param shows it
# (a TOML source is compiled first, into BUS_DIR): bus_param_of F loop.period_us.
bus_param_of() {
  local img=$1 v
  if [[ $img != *.cbp ]]; then
    img=$BUS_DIR/$(basename "$1").cbp
    "$BUS_BIN/cutbox-param" compile "$1" -o "$img" >/dev/null || bus_die "cutbox-param compile $1 failed"
  fi
  v=$("$BUS_BIN/cutbox-param" show "$img" | awk -v k="$2" '{ sub(/^\*/, ""); if ($1 == k && $2 == "=") { print $3; exit } }')
  [[ -n $v ]] || bus_die "no $2 in $img"
  echo "$v"
}

# bus_params_with FILE EXTRA_TOML: FILE = the route's profile source plus EXTRA_TOML
# (tables the profile does not set, e.g. "[trace]\nenable = true"). Natively the
# profile is the schema defaults, so FILE holds EXTRA_TOML alone. The source's
# constraint profiles (profiles = [...], relative to it) are named by their
# absolute paths in the copy, which lives elsewhere.
bus_params_with() {
  local dir=$BUS_ROOT/config/profiles
  { [[ $BUS_ROUTE == uml ]] && sed "/^profiles = /s|\"\([^\"/][^\"]*\)\"|\"$dir/\1\"|g" "$dir/emulator.toml"
    printf '\n%b\n' "$2"; } > "$1"
}

bus_log() { echo "${BUS_NAME:-bus}: $*"; }

# bus_is_can IF: the link is a CAN controller (kind "can" in `ip -details`: not vcan).
bus_is_can() { ip -details link show "$1" 2>/dev/null | grep -qE '^\s+can( |$)'; }
bus_die() { echo "${BUS_NAME:-bus}: FAIL: $*" >&2; exit 1; }

bus_init() { # DIR_PARENT
  BUS_ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
  BUS_BUILD=${CUTBOX_BUILD_DIR:-$BUS_ROOT/build/release}
  BUS_BIN=${CUTBOX_BIN_DIR:-$BUS_BUILD/bin}
  BUS_ROUTE=${CUTBOX_VCAN_ROUTE:-}
  # The interfaces (main-job.sh --master-if/--slave-if): vcan0/vcan1 in the
  # harness; on a bench two CAN FD controllers, where the box runs as a cell
  # (no --emulator: real time required, the default image, run as root).
  BUS_MASTER_IF=${BUS_MASTER_IF:-vcan0}
  BUS_SLAVE_IF=${BUS_SLAVE_IF:-vcan1}
  BUS_EMULATOR=--emulator
  local images=${CUTBOX_IMAGE_DIR:-$BUS_BUILD/config}
  if [[ -z $BUS_ROUTE ]] && bus_is_can "$BUS_MASTER_IF" && bus_is_can "$BUS_SLAVE_IF"; then
    BUS_ROUTE=bench
  fi
  case $BUS_ROUTE in
    uml) BUS_IMAGE=$images/emulator.cbp; BUS_PARAMS_SRC=$BUS_ROOT/config/profiles/emulator.toml ;;
    native) BUS_IMAGE=$images/default.cbp; BUS_PARAMS_SRC=$BUS_ROOT/config/params.toml ;;
    bench) BUS_IMAGE=$images/default.cbp; BUS_PARAMS_SRC=$BUS_ROOT/config/params.toml; BUS_EMULATOR="" ;;
    *) bus_die "CUTBOX_VCAN_ROUTE is '$BUS_ROUTE': run me through host_tools/with-vcan (or name two CAN FD controllers)" ;;
  esac
  for t in cutbox cutbox-sim cutbox-console cutbox-record cutbox-param; do
    [[ -x $BUS_BIN/$t ]] || bus_die "$BUS_BIN/$t is missing: build first (cmake --build)"
  done
  [[ -f $BUS_IMAGE ]] || bus_die "$BUS_IMAGE is missing: the build compiles it (target cutbox_images)"
  mkdir -p "$1"
  BUS_DIR=$(mktemp -d "$1/run.XXXXXX")
  BUS_PERIOD_US=$(bus_param_of "$BUS_IMAGE" loop.period_us)
  BUS_PIDS=()
  BUS_SIM_PRIO=${BUS_SIM_PRIO:-85}
  BUS_BOX_PRIO=${BUS_BOX_PRIO:-80}
  [[ $BUS_ROUTE == uml ]] && bus_tune_guest
}

# Under user-mode-linux the guest is ours (we are its root): frames sent on vcan
# reach the other sockets through the NET_RX softirq, and once the kernel has
# handed softirqs to ksoftirqd (a SCHED_OTHER thread) they wait for it. With the
# box and the nodes SCHED_FIFO and consoles being started, a node then received
# the box's commands 40 ms late, ten at once, and answered them all in one box
# cycle: babbling (MASTER_E2E, sub-code 5). ksoftirqd runs SCHED_FIFO 90, above
# every process of the test, as a real-time box gives its CAN interrupt
# thread a deliberate priority (DESIGN.md, "Real time"). Natively nothing is
# changed: the host is not ours to tune.
bus_tune_guest() {
  local p
  for p in $(pgrep ksoftirqd); do chrt -f -p 90 "$p" >/dev/null 2>&1 || bus_log "warning: chrt -f -p 90 ksoftirqd ($p) failed"; done
}

# bus_start NAME CMD ARGS...: starts CMD in the background, stdout+stderr to
# $BUS_DIR/NAME.out; its pid in BUS_PID_<NAME> (NAME: letters, digits, _).
bus_start() {
  local name=$1; shift
  "$@" >"$BUS_DIR/$name.out" 2>&1 &
  local pid=$!
  BUS_PIDS+=("$pid")
  printf -v "BUS_PID_$name" '%s' "$pid"
}

# bus_stop NAME [SIGNAL]: signals the process (default TERM) and waits for it;
# returns its exit status (128+n when a signal killed it).
bus_stop() {
  local var="BUS_PID_$1" sig=${2:-TERM}
  local pid=${!var:-}
  [[ -n $pid ]] || return 0
  kill "-$sig" "$pid" 2>/dev/null
  local rc=0
  wait "$pid" || rc=$?
  printf -v "BUS_PID_$1" '%s' ""
  return $rc
}

bus_stop_all() {
  local pid
  for pid in "${BUS_PIDS[@]}"; do kill -TERM "$pid" 2>/dev/null; done
  for _ in $(seq 50); do
    local alive=0
    for pid in "${BUS_PIDS[@]}"; do kill -0 "$pid" 2>/dev/null && alive=1; done
    [[ $alive == 0 ]] && break
    sleep 0.2
  done
  for pid in "${BUS_PIDS[@]}"; do kill -KILL "$pid" 2>/dev/null; done
  wait 2>/dev/null
  BUS_PIDS=()
}

bus_console() { "$BUS_BIN/cutbox-console" --state-file "$BUS_DIR/console.state" "$@"; }

# bus_status_json IF: one BOX_STATUS as JSON on stdout (empty on failure).
bus_status_json() { bus_console --if "${1:-$BUS_MASTER_IF}" status --json --timeout "${2:-20}" 2>/dev/null; }

# bus_field JSON KEY: a field of a status JSON object.
bus_field() { /usr/bin/python3 -c 'import json,sys; print(json.loads(sys.argv[1])[sys.argv[2]])' "$1" "$2"; }

# bus_start_box [ARGS...]: the box on vcan0 (master) / vcan1 (slave), then
# waits for its first BOX_STATUS. Extra ARGS go to cutbox (e.g. --image F or --store S).
# --emulator (CONTROL_SPEC 7 "Image and start-up"): the harness's links are
# vcan, the daemon checks it; it boots the emulator profile (image.target
# emulator) and, natively, the default (cell) image without refusing to run when
# real time fails.
bus_start_box() {
  # shellcheck disable=SC2086 # BUS_EMULATOR is empty on a bench
  bus_start box "$BUS_BIN/cutbox" $BUS_EMULATOR --master-if "$BUS_MASTER_IF" --slave-if "$BUS_SLAVE_IF" \
    --priority "$BUS_BOX_PRIO" --stats-json "$BUS_DIR/box.json" "$@"
  [[ -n $(bus_status_json "$BUS_MASTER_IF" 60) ]] || { cat "$BUS_DIR/box.out" >&2; bus_die "the box sent no BOX_STATUS"; }
}

# bus_start_sims [ARGS...]: both simulators (master on vcan0, slave on vcan1)
# on the parameters given in ARGS (e.g. --store S), then waits until the box
# reports neither ABSENT.
bus_start_sims() {
  bus_start master "$BUS_BIN/cutbox-sim" --role master --if "$BUS_MASTER_IF" --priority "$BUS_SIM_PRIO" \
    --stats-json "$BUS_DIR/master.json" ${BUS_MASTER_ARGS:-} "$@"
  bus_start slave "$BUS_BIN/cutbox-sim" --role slave --if "$BUS_SLAVE_IF" --priority "$BUS_SIM_PRIO" \
    --stats-json "$BUS_DIR/slave.json" ${BUS_SLAVE_ARGS:-} "$@"
  bus_wait_present
}

bus_wait_present() {
  local s
  for _ in $(seq 60); do
    s=$(bus_status_json "$BUS_MASTER_IF" 10)
    [[ -n $s && $(bus_field "$s" absent_mask) == 0 ]] && return 0
    sleep 0.5
  done
  bus_die "the box still reports a node ABSENT: $s"
}
