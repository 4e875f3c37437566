#!/usr/bin/env bash
# Instructions per reaction event on the liquid engine, by valgrind's callgrind over the steps only
# (docs/performance.md, "Events"): for each source tree given (a checkout, or `git archive REV | tar -x`),
# each scene's stepping (benchmarks/event_cost.py --steps-only KIND 1000 120) is counted between the
# script's two marker calls, and (scene - floor) / events is printed.
#
#   bash benchmarks/event_instructions.sh /tmp/trees/f496be5 .
set -euo pipefail
out=$(mktemp -d)
for tree in "$@"; do
  tree=$(cd "$tree" && pwd)
  declare -A total events
  for kind in ab births floor shape shape-floor; do
    (cd "$tree" && PYTHONPATH="$tree" valgrind --tool=callgrind --zero-before=cpMomentForBox \
        --dump-before=cpMomentForSegment --callgrind-out-file="$out/cg.$kind" \
        python benchmarks/event_cost.py --steps-only "$kind" 1000 120 > "$out/$kind.log" 2>&1)
    total[$kind]=$(awk '/^totals:/ {print $2}' "$out/cg.$kind.1")
    events[$kind]=$(awk '/^events/ {print $2}' "$out/$kind.log")
  done
  for kind in ab births shape; do
    floor=floor; [ "$kind" = shape ] && floor=shape-floor
    echo "$tree $kind: $(( (total[$kind] - total[$floor]) / events[$kind] )) instructions per event," \
         "run / floor $(awk -v a="${total[$kind]}" -v b="${total[$floor]}" 'BEGIN {printf "%.2f", a / b}')"
  done
  unset total events
done
rm -rf "$out"
