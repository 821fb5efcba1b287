#!/usr/bin/env bash
# Capacity of graspd replicas on this machine: starts REPLICAS graspd processes on loopback, each
# with SLOTS solve slots (--max-concurrent-solves, as the Kubernetes Deployment sets them), and
# drives them closed loop with graspbench through one round_robin target with CALLERS callers
# (default twice the slots in all, so that every slot is busy while a caller waits for its answer;
# the calls that find a replica's slots taken are refused at once, RESOURCE_EXHAUSTED), for
# REPETITIONS runs of DURATION seconds. Prints each run and the median and range of the answered
# plans per second (the capacity) and of their p50/p99 latencies. graspbench runs on the same cores.
# Usage: tests/bench/capacity.sh [REPLICAS [SLOTS [DURATION [REPETITIONS [CALLERS]]]]]
#        (default 1 2 10 5, callers 2 x REPLICAS x SLOTS)
# Needs build/server/graspd and build/client/graspbench (GRASP_BUILD_DIR for another build).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
build="${GRASP_BUILD_DIR:-$root/build}"
replicas="${1:-1}"
slots="${2:-2}"
duration="${3:-10}"
repetitions="${4:-5}"

dir="$(mktemp -d)"
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
  wait 2>/dev/null || true
  rm -rf "$dir"
}
trap cleanup EXIT

target="ipv4:"
for i in $(seq "$replicas"); do
  "$build/server/graspd" --listen 127.0.0.1:0 --port-file "$dir/port$i" --log-level warn \
    --max-concurrent-solves "$slots" 2> "$dir/graspd$i.log" &
  pids+=("$!")
done
for i in $(seq "$replicas"); do
  for _ in $(seq 100); do [ -s "$dir/port$i" ] && break; sleep 0.1; done
  [ -s "$dir/port$i" ] || { echo "capacity: graspd $i did not start" >&2; cat "$dir/graspd$i.log" >&2; exit 1; }
  target+="$([ "$i" -gt 1 ] && echo ,)127.0.0.1:$(cat "$dir/port$i")"
done

callers="${5:-$((2 * replicas * slots))}"
echo "replicas $replicas, $slots slots each, $callers callers, ${duration} s x $repetitions, $(nproc) cores"
for r in $(seq "$repetitions"); do
  "$build/client/graspbench" --server "$target" --request "$root/tests/data/paper_sphere.request.json" \
    --concurrency "$callers" --duration "$duration" --json > "$dir/run$r.json" || true
done
/usr/bin/python3 - "$dir" "$repetitions" <<'PY'
import json, statistics, sys
d, n = sys.argv[1], int(sys.argv[2])
runs = [json.load(open("%s/run%d.json" % (d, r))) for r in range(1, n + 1)]
for r in runs:
    print("  %.0f plans/s  p50 %.2f ms  p99 %.2f ms  answered %d  refused or failed %s" %
          (r["requests_per_s"], r["p50_ms"], r["p99_ms"], r["ok"], r.get("error_codes", {}) or 0))
for key, unit in (("requests_per_s", "plans/s"), ("p50_ms", "ms p50"), ("p99_ms", "ms p99")):
    v = [r[key] for r in runs]
    print("median %.2f %s (range %.2f to %.2f)" % (statistics.median(v), unit, min(v), max(v)))
PY
