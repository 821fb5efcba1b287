#!/usr/bin/env bash
# Two builds' in-process benchmarks side by side in one run: for each of ROUNDS rounds, each
# build's graspplan_bench runs the benchmarks matching FILTER (REPS repetitions), the builds taking
# turns, so that both see the same machine. Prints per benchmark and build the median of the
# rounds' medians and the range of the rounds' medians (real time), and the counters of the last round.
# Usage: tests/bench/compare_core.sh BUILD_A BUILD_B [ROUNDS [FILTER [REPS]]]   (default 3, the
#        README's speed rows, 3)
set -euo pipefail
a="$1"
b="$2"
rounds="${3:-3}"
filter="${4:-PlanGrasp/bh3/(auto|ipopt)/cold/paper|PlanGrasp/bh3/auto/(warm|cold/random)|PlanGrasp/(allegro|shadow)/auto/cold}"
reps="${5:-3}"
dir="$(mktemp -d)"
trap 'rm -rf "$dir"' EXIT
echo "A $a, B $b; $rounds rounds of $reps repetitions; $(nproc) cores; filter $filter"
for r in $(seq "$rounds"); do
  for which in A B; do
    build="$a"
    [ "$which" = B ] && build="$b"
    "$build/tests/bench/graspplan_bench" --benchmark_filter="$filter" --benchmark_repetitions="$reps" \
      --benchmark_report_aggregates_only=true --benchmark_format=json > "$dir/$which-$r.json" 2> /dev/null
  done
done
/usr/bin/python3 - "$dir" "$rounds" <<'PY'
import json, statistics, sys
d, rounds = sys.argv[1], int(sys.argv[2])
rows = {}
for which in "AB":
    for r in range(1, rounds + 1):
        for bm in json.load(open(f"{d}/{which}-{r}.json"))["benchmarks"]:
            if bm.get("aggregate_name") != "median":
                continue
            scale = {"ns": 1e-3, "us": 1.0, "ms": 1e3, "s": 1e6}[bm["time_unit"]]
            counters = {k: v for k, v in bm.items() if k in ("dxt", "starts", "solver_iterations", "optimal_fraction", "mean_dxt", "starts_per_plan", "iterations_per_plan")}
            rows.setdefault(bm["run_name"], {}).setdefault(which, []).append((bm["real_time"] * scale, counters))
def fmt(us):
    return f"{us / 1e3:.3g} ms" if us >= 1e3 else f"{us:.3g} us"
for name, by in rows.items():
    print(name)
    for which in "AB":
        if which not in by:
            continue
        t = [x[0] for x in by[which]]
        c = " ".join(f"{k}={v:.6g}" for k, v in by[which][-1][1].items())
        print(f"  {which}: median {fmt(statistics.median(t))}  range {fmt(min(t))} .. {fmt(max(t))}  {c}")
    if "A" in by and "B" in by:
        ratio = statistics.median(x[0] for x in by["A"]) / statistics.median(x[0] for x in by["B"])
        print(f"  A/B {ratio:.2f}")
PY
