#!/usr/bin/env bash
# Two builds of graspd side by side in one run: for each of REPETITIONS rounds, each build's graspd
# is started on loopback and driven by its own graspbench with 1 caller (the latency of one call
# at a time, as a teleoperation client makes them) and with 16 callers (throughput), DURATION
# seconds each, the builds taking turns. Prints the median and range of plans/s and of p50/p99 per
# build and load.
# Usage: tests/bench/compare_builds.sh BUILD_A BUILD_B [DURATION [REPETITIONS]]   (default 5 5)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
a="$1"
b="$2"
duration="${3:-5}"
repetitions="${4:-5}"
dir="$(mktemp -d)"
pid=""
cleanup() {
  [ -n "$pid" ] && kill "$pid" 2>/dev/null || true
  wait 2>/dev/null || true
  rm -rf "$dir"
}
trap cleanup EXIT

echo "A $a, B $b; ${duration} s x $repetitions rounds; $(nproc) cores"
for r in $(seq "$repetitions"); do
  for which in A B; do
    build="$a"
    [ "$which" = B ] && build="$b"
    rm -f "$dir/port"
    "$build/server/graspd" --listen 127.0.0.1:0 --port-file "$dir/port" --log-level warn \
      --max-concurrent-solves 64 2> "$dir/graspd.log" &
    pid="$!"
    for _ in $(seq 100); do [ -s "$dir/port" ] && break; sleep 0.1; done
    [ -s "$dir/port" ] || { echo "compare_builds: graspd of $build did not start" >&2; cat "$dir/graspd.log" >&2; exit 1; }
    for callers in 1 16; do
      "$build/client/graspbench" --server "127.0.0.1:$(cat "$dir/port")" \
        --request "$root/tests/data/paper_sphere.request.json" --concurrency "$callers" \
        --duration "$duration" --json > "$dir/$which-$callers-$r.json" || true
    done
    kill "$pid"
    wait "$pid" 2>/dev/null || true
    pid=""
  done
done
/usr/bin/python3 - "$dir" "$repetitions" <<'PY'
import json, statistics, sys
d, n = sys.argv[1], int(sys.argv[2])
for callers in (1, 16):
    for which in ("A", "B"):
        runs = [json.load(open("%s/%s-%d-%d.json" % (d, which, callers, r))) for r in range(1, n + 1)]
        parts = []
        for key, unit in (("requests_per_s", "plans/s"), ("p50_ms", "ms p50"), ("p99_ms", "ms p99")):
            v = [x[key] for x in runs]
            parts.append("%.2f %s (%.2f-%.2f)" % (statistics.median(v), unit, min(v), max(v)))
        print("%s, %2d caller%s: %s" % (which, callers, "" if callers == 1 else "s", ";  ".join(parts)))
PY
