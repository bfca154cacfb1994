#!/bin/bash
# Steps/s of 2 remote actors over the link (tls/ and tcp/ on loopback) against 2 local actors,
# the same run otherwise (pr2, individual k=4, 2 actors x 4 envs, 122 880 steps, no recording).
# Rounds alternate the three modes, so a slower stretch of a noisy machine hits all of them.
#
#   docs/bench/link_ratio.sh [ROUNDS]     (run from the repository root after a release build)
#
# Prints one line per run and, at the end, the median steps/s of each mode and its ratio to
# local actors. Run it on an idle machine: no build, no sweep.
set -euo pipefail
rounds=${1:-3}
L=target/release/ganglion-learner
A=target/release/ganglion-actor
d=$(mktemp -d)
trap 'kill $(jobs -p) 2>/dev/null; rm -rf "$d"' EXIT
$L keys --out "$d/keys" --actors 2 >/dev/null 2>&1
common=(--env pr2 --policy individual --feature-dim 4 --steps 122880 --seed 1 --record none --json)
sps() { python3 -c 'import json,sys; print(json.loads(sys.stdin.read().strip().splitlines()[-1])["steps_per_s"])'; }
local_run() {
  GANGLION_IOX_PREFIX=lrL$$_ $L train "${common[@]}" --actors 2 --envs-per-actor 4 --run-dir "$d/run-$1" 2>/dev/null | sps
}
remote_run() { # PROTO TAG
  local port=$((20000 + RANDOM % 20000)) tls=() atls=()
  if [ "$1" = tls ]; then tls=(--tls "$d/keys/learner"); fi
  GANGLION_IOX_PREFIX=lrR$$_ $L train "${common[@]}" --actors 2 --envs-per-actor 4 --spawn none \
    --listen "$1/127.0.0.1:$port" "${tls[@]}" --verify-rollouts 0 --run-dir "$d/run-$2" > "$d/out-$2" 2>/dev/null &
  local lp=$!
  for k in 0 1; do
    if [ "$1" = tls ]; then atls=(--tls "$d/keys/actor-$k"); fi
    GANGLION_IOX_PREFIX=lrA$$_$k $A --connect "$1/127.0.0.1:$port" "${atls[@]}" --actor-id $k >/dev/null 2>&1 &
  done
  wait $lp
  sps < "$d/out-$2"
}
declare -A all
for r in $(seq 1 "$rounds"); do
  for mode in local tls tcp; do
    if [ $mode = local ]; then v=$(local_run "$mode$r"); else v=$(remote_run $mode "$mode$r"); fi
    echo "round $r $mode: $v steps/s"
    all[$mode]="${all[$mode]:-} $v"
  done
  wait
done
python3 - "${all[local]}" "${all[tls]}" "${all[tcp]}" <<'PY'
import statistics, sys
m = [statistics.median(float(x) for x in a.split()) for a in sys.argv[1:4]]
print(f"median steps/s: local {m[0]:.0f}, tls/ {m[1]:.0f} ({m[1]/m[0]:.2f} of local), tcp/ {m[2]:.0f} ({m[2]/m[0]:.2f})")
PY
