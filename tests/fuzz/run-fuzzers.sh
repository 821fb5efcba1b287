#!/usr/bin/env bash
# Long fuzz runs of the three libFuzzer targets, one after the other (tests/fuzz/README.md).
#
#   tests/fuzz/run-fuzzers.sh [SECONDS] [BUILD_DIR]
#
# SECONDS per target (default 600); BUILD_DIR defaults to build-fuzz/ in the repository (ignored by
# git). Configures a Clang 14 build with libFuzzer, ASan and UBSan (RelWithDebInfo), builds the three
# fuzzers (JOBS parallel jobs, default 2), runs each on a fresh working copy of its committed corpus
# (BUILD_DIR/fuzz-run/<target>/corpus; the source tree is never written) and prints per target:
# executions, exec/s, cov, ft, corpus units, crashes/leaks/timeouts/ooms. Exits non-zero on any.
# Logs and artifacts stay in BUILD_DIR/fuzz-run/<target>/.
set -euo pipefail

seconds=${1:-600}
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
src=$(cd "$here/../.." && pwd)
build=${2:-$src/build-fuzz}
jobs=${JOBS:-2}
cxx=${CXX_FUZZ:-clang++-14}

if ! [[ $seconds =~ ^[0-9]+$ ]] || [ "$seconds" -lt 1 ]; then
  echo "usage: $0 [SECONDS] [BUILD_DIR]" >&2
  exit 2
fi
command -v "$cxx" >/dev/null || { echo "$cxx not found (apt-get install clang-14 libclang-rt-14-dev)" >&2; exit 2; }

generator=()
command -v ninja >/dev/null && [ ! -f "$build/Makefile" ] && generator=(-G Ninja)
cmake -S "$src" -B "$build" "${generator[@]}" -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_CXX_COMPILER="$cxx" -DGRASP_BUILD_FUZZERS=ON -DGRASP_SANITIZE="address;undefined" \
  -DGRASP_BUILD_TESTS=ON -DGRASP_BUILD_SERVICE=ON -DGRASP_BUILD_BENCHMARKS=OFF >/dev/null
cmake --build "$build" -j "$jobs" --target requests_fuzzer urdf_fuzzer metadata_fuzzer

export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1}

failed=0
summary=()
for name in requests urdf metadata; do
  exe=$(find "$build/tests/fuzz" -maxdepth 1 -name "${name}_fuzzer" -type f | head -n 1)
  [ -n "$exe" ] || { echo "no ${name}_fuzzer in $build/tests/fuzz" >&2; exit 1; }
  work="$build/fuzz-run/$name"
  rm -rf "$work"
  mkdir -p "$work/artifacts"
  cp -R "$here/corpus/$name" "$work/corpus"
  seeds=$(find "$work/corpus" -type f | wc -l)
  echo "=== ${name}_fuzzer: $seconds s on $seeds seeds (log: $work/fuzz.log)"
  start=$(date +%s)
  set +e
  (cd "$work" && "$exe" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -max_len=8192 \
     -dict="$here/$name.dict" -print_final_stats=1 -artifact_prefix="$work/artifacts/" \
     "$work/corpus") >"$work/fuzz.log" 2>&1
  rc=$?
  set -e
  elapsed=$(( $(date +%s) - start ))
  count() { find "$work/artifacts" -maxdepth 1 -name "$1-*" | wc -l; }
  crashes=$(count crash); leaks=$(count leak); timeouts=$(count timeout); ooms=$(count oom)
  last=$(grep -E '^#[0-9]+' "$work/fuzz.log" | tail -n 1 || true)
  stat() { sed -n "s/^stat::$1: *//p" "$work/fuzz.log" | tail -n 1; }
  execs=$(stat number_of_executed_units)
  rate=$(stat average_exec_per_sec)
  cov=$(sed -n 's/.* cov: \([0-9]*\).*/\1/p' <<<"$last")
  ft=$(sed -n 's/.* ft: \([0-9]*\).*/\1/p' <<<"$last")
  corp=$(sed -n 's/.* corp: \([0-9]*\/[0-9A-Za-z]*\).*/\1/p' <<<"$last")
  line="${name}_fuzzer: ${elapsed} s, executions ${execs:-?}, exec/s ${rate:-?}, cov ${cov:-?}, ft ${ft:-?}, corpus ${corp:-?} (units/bytes), crashes ${crashes}, leaks ${leaks}, timeouts ${timeouts}, ooms ${ooms}, exit ${rc}"
  echo "$line"
  summary+=("$line")
  if [ "$rc" -ne 0 ] || [ $((crashes + leaks + timeouts + ooms)) -ne 0 ]; then
    failed=1
    echo "--- ${name}_fuzzer failed; end of its log:"
    tail -n 60 "$work/fuzz.log"
    ls -l "$work/artifacts"
  fi
done

echo "=== summary"
printf '%s\n' "${summary[@]}"
exit $failed
