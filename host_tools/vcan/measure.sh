#!/usr/bin/env bash
# Measures what the vcan harness route costs: harness start-to-exit time, the
# cost of a system call, periodic-loop latency (own loop and cyclictest), CAN FD
# over raw sockets, and whether UBSan and ASan binaries run there. Figures go
# into docs/vcan.md. Options go to host_tools/with-vcan: --route auto|native|uml,
# --timeout SECONDS, --verbose (also --help, --version).
# Needs gcc; uses cyclictest (Debian rt-tests) when installed.
set -uo pipefail
here=$(cd "$(dirname "$0")" && pwd)
W=$here/../with-vcan
prog=measure.sh
usage_lines="usage: measure.sh [--route auto|native|uml] [--timeout SECONDS] [--verbose]"
# The command-line conventions of every cutbox tool (rtos_shim/command_line.h):
# --help: the usage and the comment above on stdout, exit 0; --version: the
# commit and the parameter schema, exit 0; a usage error: what is wrong and the
# usage on stderr, exit 2.
show_help() { echo "$usage_lines"; echo; sed -n '2,/^set -/{/^#/{s/^# \{0,1\}//;p}}' "${BASH_SOURCE[0]}"; exit 0; }
show_version() { exec /usr/bin/python3 "$here/../support/cutbox_version.py" "$prog"; }
usage_error() { printf "%s: %s\n%s\nTry '%s --help'.\n" "$prog" "$1" "$usage_lines" "$prog" >&2; exit 2; }
route_args=()
while [ $# -gt 0 ]; do
  case $1 in
    --route | --timeout) [ $# -ge 2 ] || usage_error "$1 needs a value"; route_args+=("$1=$2"); shift 2 ;;
    --route=* | --timeout=* | -v | --verbose) route_args+=("$1"); shift ;;
    -h | --help) show_help ;;
    --version) show_version ;;
    -*) usage_error "unknown option '$1'" ;;
    *) usage_error "unexpected argument '$1'" ;;
  esac
done
for a in "${route_args[@]}"; do
  case $a in
    --route=*)
      case ${a#*=} in auto | native | uml) ;; *) usage_error "--route wants auto, native or uml, got '${a#*=}'" ;; esac ;;
    --timeout=*)
      case ${a#*=} in
        '' | *[!0-9]* | 0) usage_error "--timeout wants a positive whole number of seconds, got '${a#*=}'" ;;
      esac ;;
  esac
done
b=$(mktemp -d /tmp/vcan-measure.XXXXXX)
trap 'rm -rf "$b"' EXIT
cc=${CC:-gcc}
for f in canfd_probe syscall_bench period_loop; do
  "$cc" -O2 -Wall -Wextra -o "$b/$f" "$here/$f.c" || exit 1
done
"$cc" -O1 -g -fsanitize=undefined -o "$b/ubsan_probe" "$here/sanitizer_probe.c" || exit 1
"$cc" -O1 -g -fsanitize=address -o "$b/asan_probe" "$here/sanitizer_probe.c" || exit 1

echo "== host: $(uname -r), $(nproc) CPUs, load average $(cut -d' ' -f1-3 /proc/loadavg)"
echo "== host baseline (no vcan needed)"
"$b/syscall_bench" 10000
"$b/period_loop" 4000 5
"$b/period_loop" 1000 5

echo "== harness start-to-exit for 'true' (boot + power-off), 3 runs"
for i in 1 2 3; do
  s=$(date +%s.%N)
  "$W" "${route_args[@]}" -- true </dev/null 2>/dev/null || echo "run $i failed"
  e=$(date +%s.%N)
  awk -v s="$s" -v e="$e" 'BEGIN { printf "with-vcan -- true: %.2f s\n", e - s }'
done

echo "== inside the harness"
cd "$b" && "$W" "${route_args[@]}" -- bash -c '
  echo "route: $CUTBOX_VCAN_ROUTE, kernel $(uname -r), load average $(cut -d" " -f1-3 /proc/loadavg)"
  ip -details link show vcan0 | head -1
  ./canfd_probe vcan0 && ./canfd_probe vcan1
  for i in 1 2 3; do ./syscall_bench 10000; done
  ./period_loop 4000 5
  ./period_loop 1000 5
  if command -v cyclictest >/dev/null; then
    for i in 4000 1000; do
      echo "cyclictest -q -m -p 80 -i $i -D 10 -h 200000:"
      cyclictest -q -m -p 80 -i "$i" -D 10 -h 200000 2>/dev/null > ct.txt
      grep -E "^# (Total|Min Latencies|Avg Latencies|Max Latencies)" ct.txt | tr "\n" " "; echo
      awk -v p="$i" "!/^#/ && NF==2 { n+=\$2; if (\$1>1000) a+=\$2; if (\$1>p) b+=\$2; if (\$1>40000) c+=\$2 }
        END { printf \"  samples %d, over 1 ms %d, over one period %d, over 40 ms %d\\n\", n, a, b, c }" ct.txt
    done
  else
    echo "cyclictest not installed (apt-get install rt-tests)"
  fi
  candump -n 2 vcan1 > candump.txt & p=$!; sleep 0.5
  cansend vcan1 123##1AABBCCDD; cansend vcan1 7FF##0112233445566778899AABBCCDDEEFF
  wait $p; echo "candump:"; cat candump.txt
  ./ubsan_probe > ubsan.txt 2>&1; echo "ubsan_probe exit $?: $(grep -c "runtime error" ubsan.txt) runtime error report(s)"
  ./asan_probe > asan.txt 2>&1; echo "asan_probe exit $?: $(head -1 asan.txt | cut -c1-120)"; grep -m1 -E "ERROR: AddressSanitizer|Shadow memory" asan.txt
'
