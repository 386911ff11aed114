#!/usr/bin/env bash
# Runs INSIDE the vcan harness (ctest vcan_bus_conformance; one boot for all).
# CI runs 11 of the 21 cases below (marked "ci" at the end of this file);
# CUTBOX_CONFORMANCE_CASES=all runs every one.
# cutbox-conformance against cutbox-sim, one node at a time on its own bus (no
# box), on the route's profile:
#   the master and the slave simulators conform (exit 0, every check PASS);
#   a node breaking the contract does not, and the failing check names the rule:
#     --bad ignore_hold (master, slave)  -> hold (and bound: its probes rest on Enable = 0)
#     --bad ignore_watchdog (slave)      -> watchdog (and what needs the watchdog to
#                                           expire: latch, baseline, cycle, answers,
#                                           badframe, and the re-key it starts:
#                                           replay_cmd, replay_key_session, old_session)
#     --bad wrong_echo (master)          -> answers (and what is judged per
#                                           answer: na reads the next phase's; cycle
#                                           sees its echoes go backwards; limited;
#                                           mac, replay_key_session)
#   and the stricter contract of CONTROL_SPEC 7 "Device contract":
#     --bad resume_without_disable (master, slave) -> latch
#     --bad old_cycle (slave)            -> cycle
#     --bad no_wrench_bound (master, slave) -> bound (and limited: it never bounds)
#     --bad no_limited_bit (master)      -> limited
#     --bad no_torque_bound (slave)      -> limited (the torque-only probe and the
#                                           torque ramp: the force is still bounded)
#     --bad safe_on_bad_frame (master)   -> badframe (safe early on a bad frame)
#     --bad bad_frame_talks (slave)      -> badframe (no free-running, watchdog fed)
#     a slave declaring its limits (--force-limit 20 --force-rate-limit 1000
#     --torque-rate-limit 100 on the simulator, --node-force-limit 20
#     --node-rate-limit 1000 --node-torque-rate-limit 100 on the tool) conforms;
#     the tool holding a slave bounded at 40 N to a declared 15 N -> bound
#   and authentication (the tool plays the box's side of the handshake
#   on the public TEST keys). The node's authentication is role-independent
#   (one DeviceNode for both roles, host_tools/sim/device_node.h), so each case
#   runs against one role only:
#     --bad wrong_key (master)           -> mac (and replay_cmd: a node that checks
#                                           no MAC takes a replayed command too)
#     --bad replayed_command (slave)     -> replay_cmd
#     --bad replayed_key_session (master) -> replay_key_session (and old_session: a
#                                           node adopting any KEY_SESSION adopts the
#                                           old one during a re-key too)
#     --bad old_session (slave)          -> old_session
#   each with exit 1 and (but where "and" is said above) every other check still PASS.
set -uo pipefail
BUS_NAME=bus_conformance_test
. "$(dirname "$0")/../../host_tools/vcan/buslib.sh"
bus_init "${TMPDIR:-/tmp}/cutbox-vcan-tests"
trap 'bus_stop_all; [[ ${keep:-0} == 1 ]] || rm -rf "$BUS_DIR"' EXIT
t0=$(date +%s.%N)
[[ -x $BUS_BIN/cutbox-conformance ]] || bus_die "$BUS_BIN/cutbox-conformance is missing"
params=$BUS_PARAMS_SRC
BUS_PERIOD_US=$(bus_param_of "$params" loop.period_us)  # what the box runs on
failed=0
bus_log "route $BUS_ROUTE, period $BUS_PERIOD_US us, parameters $params"

run_case_once() { # role bad want [label]; want: - (conforms), CHECK (exactly it fails), CHECK+ (it and maybe
  # others), CHECK1,CHECK2 (exactly these fail); SIM_ARGS / CONF_ARGS: extra arguments of either.
  # Returns 1 when the verdict is not the one wanted.
  local role=$1 bad=$2 want=$3 label=${4:-} ifn name verdict=0
  ifn=$([[ $role == master ]] && echo vcan0 || echo vcan1)
  name="$role${bad:+ --bad $bad}${label:+ $label}"
  # shellcheck disable=SC2086 # SIM_ARGS is a list of words
  bus_start node "$BUS_BIN/cutbox-sim" --role "$role" --if "$ifn" --priority "$BUS_SIM_PRIO" --shape hold \
    --params "$params" ${bad:+--bad "$bad"} ${SIM_ARGS:-}
  sleep 0.5
  local json=$BUS_DIR/conf-$role-${bad:-good}${label:+-$label}.json rc=0 c0 c1
  c0=$(date +%s.%N)
  # shellcheck disable=SC2086 # CONF_ARGS is a list of words
  "$BUS_BIN/cutbox-conformance" --role "$role" --if "$ifn" --params "$params" --seconds 2 --json "$json" \
    --priority "$BUS_BOX_PRIO" ${CONF_ARGS:-} \
    >"$BUS_DIR/conf.out" 2>&1 || rc=$?
  c1=$(date +%s.%N)
  bus_stop node
  sed 's/^/    /' "$BUS_DIR/conf.out"
  /usr/bin/python3 - "$json" "$rc" "$want" "$name" <<'EOF' || verdict=1
import json, sys
path, rc, want, name = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4]
try:
    r = json.load(open(path))
except OSError as e:
    print(f"bus_conformance_test: FAIL: {name}: no report ({e}), exit {rc}")
    sys.exit(1)
failed = sorted(k for k, v in r["checks"].items() if not v["pass"])
if want == "-":
    ok = rc == 0 and not failed
    what = "conforms: exit 0, every check PASS"
elif want.endswith("+"):
    ok = rc == 1 and want[:-1] in failed
    what = f"does not conform: exit 1, the '{want[:-1]}' check fails (others may follow from it)"
elif "," in want:
    ok = rc == 1 and failed == sorted(want.split(","))
    what = f"does not conform: exit 1, exactly the checks {sorted(want.split(','))} fail"
else:
    ok = rc == 1 and failed == [want]
    what = f"does not conform: exit 1, exactly the '{want}' check fails"
print(f"bus_conformance_test: {'ok' if ok else 'FAIL'}: {name} {what} (exit {rc}, failed {failed})")
sys.exit(0 if ok else 1)
EOF
  bus_log "measure: $name: $(awk -v a="$c0" -v b="$c1" 'BEGIN { printf "%.1f", b - a }') s; $(/usr/bin/python3 -c '
import json, sys; r = json.load(open(sys.argv[1]))
print("free-running %.1f / %.1f frames/s, node safe %.1f ms after the box fell silent, move %.2f mm, hold %.3f mm, "
      "bound ratio %.2f (force) %.2f (torque), KEY_HELLO %.1f / %.1f per second (unkeyed / re-keying), "
      "moved %.3f mm under forged commands" % (
    r["rate_listen_fps"], r["rate_silent_fps"], r["watchdog_safe_ms"], r["move_mm"], r["hold_mm"],
    r["bound_ratio_force"], r["bound_ratio_torque"], r["hello_fps"], r["hello_rekey_fps"], r["forged_moved_mm"]))' \
    "$json" 2>/dev/null)"
  return $verdict
}

# A case is judged on an emulated CPU under a shared host: a verdict that is
# not the wanted one is run once more, and both verdicts stay in the log. More
# than one case needing its second run fails the test (a timing rule that is
# too tight, or a node that misbehaves now and then).
retried=0
run_case() { # run_case_once's arguments
  if run_case_once "$@"; then
    return 0
  fi
  retried=$((retried + 1))
  bus_log "case $1${2:+ --bad $2}${4:+ $4}: not the verdict wanted; running it once more (second runs so far: $retried)"
  run_case_once "$@" || failed=1
  [[ $retried -le 1 ]] || failed=1
}

# CI runs the cases marked "ci" (each case is a node start and some 17 s of phases:
# all 22 took 370-410 s, a seventh of the CI budget): both nodes conforming, the
# declared limits, one case per family of the older checks and every
# authentication case. CUTBOX_CONFORMANCE_CASES=all runs every case (the
# benchmark and release runs: docs/vcan.md).
all_cases=${CUTBOX_CONFORMANCE_CASES:-ci}
case $all_cases in ci | all) ;; *) bus_die "CUTBOX_CONFORMANCE_CASES wants ci or all, got '$all_cases'" ;; esac
ran=0
case_if() { # ci|all, then run_case's arguments
  local set=$1; shift
  if [[ $set == ci || $all_cases == all ]]; then
    run_case "$@"
    ran=$((ran + 1))
  fi
}
case_if ci master "" -
case_if ci slave "" -
case_if all master ignore_hold hold+
case_if ci slave ignore_hold hold+
case_if ci slave ignore_watchdog watchdog+
case_if all master wrong_echo answers+
case_if all master resume_without_disable latch
case_if ci slave resume_without_disable latch
case_if all slave old_cycle cycle
case_if all master no_wrench_bound bound+
case_if all slave no_wrench_bound bound+
case_if all master no_limited_bit limited
case_if all slave no_torque_bound limited
case_if ci master safe_on_bad_frame badframe
case_if all slave bad_frame_talks badframe
SIM_ARGS="--force-limit 20 --force-rate-limit 1000 --torque-rate-limit 100" \
  CONF_ARGS="--node-force-limit 20 --node-rate-limit 1000 --node-torque-rate-limit 100" \
  case_if ci slave "" - declared-limits
CONF_ARGS="--node-force-limit 15" case_if all slave "" bound+ over-its-declared-limit
# A force sensor whose bias at rest is beyond what the box can tare (CONTROL_SPEC 8).
SIM_ARGS="--force-bias 4,0,0,0" case_if ci slave "" rest untareable-bias
case_if ci master wrong_key mac,replay_cmd
case_if ci slave replayed_command replay_cmd
case_if ci master replayed_key_session old_session,replay_key_session
case_if ci slave old_session old_session
bus_log "cases: $ran of 22 ($all_cases; CUTBOX_CONFORMANCE_CASES=all runs all 22), $retried run twice (at most 1)"
bus_log "measure: wall time $(awk -v a="$t0" -v b="$(date +%s.%N)" 'BEGIN { printf "%.1f", b - a }') s (inside the harness)"
if [[ $failed != 0 ]]; then
  keep=1
  bus_log "FAIL; run directory kept: $BUS_DIR"
  exit 1
fi
bus_log "all passed"
