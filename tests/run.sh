#!/usr/bin/env bash
# Runs every test on a fresh Debian 12 machine: installs missing packages, configures, builds and
# runs, in three stages (each its own build directory):
#   plain  the whole ctest suite, Release build with the default compiler (the fuzz targets replay
#          their corpus; the overload soak runs here; so do the deployment tests: the container
#          image is built with podman and run from its root, the Kubernetes manifests rendered);
#   asan   the whole suite again under AddressSanitizer + UndefinedBehaviorSanitizer (Clang 14),
#          plus a short libFuzzer run of each fuzz target (the soak is left out: its latency
#          criterion means nothing at the sanitizer's speed);
#   tsan   the concurrency tests under ThreadSanitizer (Clang 14).
# Any sanitizer report fails the test that caused it. ctest runs one job per core: the in-process
# tests side by side, every test that starts a process or a server alone (tests/CMakeLists.txt).
#
# Nothing drops out silently: a stage that selects no test fails (--no-tests=error), so does each
# name pattern of the TSan selection that matches none, and so does a skipped test (a tool it needs
# is missing: exit 77, GTEST_SKIP) unless GRASP_ALLOWED_SKIPS names it (comma-separated ctest
# names; "all" for any): the environment's word that the tool is not expected there. Each stage
# ends with its list of skipped tests ("0 skipped" when none).
#
# Usage: tests/run.sh [--stages plain,asan,tsan] [extra ctest arguments]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${GRASP_BUILD_DIR:-$root/build}"
stages="plain,asan,tsan"
if [ "${1:-}" = "--stages" ]; then
  stages="$2"
  shift 2
fi
jobs="$(nproc)"

"$root/deploy/install-deps.sh"
if [[ ",$stages," == *,plain,* ]]; then
  "$root/deploy/install-deps.sh" --image  # podman, debootstrap: the image test (deploy_image) builds it
  "$root/deploy/install-deps.sh" --lint   # buf (npm): the proto linter test (buf_lint)
fi
if [[ ",$stages," == *,asan,* || ",$stages," == *,tsan,* ]]; then
  "$root/deploy/install-deps.sh" --sanitizers
fi

# Each stage's start and, when it passes, its duration (the figures the README quotes).
stage_name="" stage_start=0
stage() {
  stage_name="$1" stage_start=$SECONDS
  echo "=== tests/run.sh: $1 ===" >&2
}
passed() { echo "=== tests/run.sh: $stage_name passed in $((SECONDS - stage_start)) s ===" >&2; }

# ctest with the stage's arguments: fails on a failed test, on no test selected, and on a skipped
# test GRASP_ALLOWED_SKIPS does not name; says which tests were skipped.
allowed_skips=",${GRASP_ALLOWED_SKIPS:-},"
run_ctest() {
  local log
  log="$(mktemp)"
  local rc=0
  ctest --no-tests=error "$@" 2>&1 | tee "$log" || rc=$?
  # ctest's summary: "The following tests did not run:" then "  12 - name (Skipped)" (or Disabled).
  local skipped=() unexpected=()
  mapfile -t skipped < <(sed -n 's/^[[:space:]]*[0-9][0-9]* - \(.*\) (\(Skipped\|Disabled\))$/\1/p' "$log")
  rm -f "$log"
  for t in "${skipped[@]}"; do
    [[ "$allowed_skips" == *",all,"* || "$allowed_skips" == *",$t,"* ]] || unexpected+=("$t")
  done
  echo "=== tests/run.sh: $stage_name: ${#skipped[@]} skipped${skipped:+: ${skipped[*]}} ===" >&2
  if [ ${#unexpected[@]} -gt 0 ]; then
    echo "=== tests/run.sh: $stage_name: skipped, and GRASP_ALLOWED_SKIPS does not name them: ${unexpected[*]} (install what they need: deploy/install-deps.sh) ===" >&2
    return 1
  fi
  return "$rc"
}

if [[ ",$stages," == *,plain,* ]]; then
  stage "plain (Release)"
  cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=Release
  cmake --build "$build" -j "$jobs"
  run_ctest --test-dir "$build" --output-on-failure -j "$jobs" "$@"
  passed
fi

# Reports go to stderr and end the process with an error; leaks are checked at exit (ASan).
export ASAN_OPTIONS="detect_leaks=1:abort_on_error=0:detect_stack_use_after_return=1:strict_string_checks=1"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
export TSAN_OPTIONS="halt_on_error=1:second_deadlock_stack=1:suppressions=$root/tests/tsan.supp"
clang=(-DCMAKE_CXX_COMPILER=clang++-14 -DCMAKE_BUILD_TYPE=RelWithDebInfo -DGRASP_BUILD_BENCHMARKS=OFF)

if [[ ",$stages," == *,asan,* ]]; then
  stage "asan (AddressSanitizer + UndefinedBehaviorSanitizer, Clang 14, with the fuzzers)"
  cmake -S "$root" -B "$build-asan" "${clang[@]}" -DGRASP_SANITIZE="address;undefined" -DGRASP_BUILD_FUZZERS=ON
  cmake --build "$build-asan" -j "$jobs"
  run_ctest --test-dir "$build-asan" --output-on-failure -j "$jobs" -LE soak "$@"
  passed
fi

if [[ ",$stages," == *,tsan,* ]]; then
  stage "tsan (ThreadSanitizer, Clang 14: the concurrency tests)"
  cmake -S "$root" -B "$build-tsan" "${clang[@]}" -DGRASP_SANITIZE=thread
  cmake --build "$build-tsan" -j "$jobs" --target core_tests server_tests server_unit_tests graspd graspctl graspbench
  # The concurrency tests, by name: every pattern must match at least one test (a renamed test
  # must not leave the stage quietly).
  concurrency=(
    'Planner\.EightThreads' 'Planner\.StopTokenFromAnotherThread'
    'Service\.SixteenConcurrent' 'Service\.StreamAnswersInOrder' 'Service\.StreamNewestFrameWins'
    'Graspd\.AStreamSentFaster' 'Graspd\.CallsQueueForASlot' 'Graspd\.AQueuedCallWaits' 'Graspd\.WithoutAQueue'
    'Graspd\.ABurstAgainstTheDefaults' 'Graspd\.CancelAndDeadline' 'Graspd\.SigtermWith'
    'Graspd\.OpenStreamsAreBounded' 'SolveQueue\.' 'Faults\.' 'LoadBalancing\.AReplicaKilled'
    'Metrics\.EndpointCounts' 'ConnectionGate\.' 'FrameMailboxTest\.'
  )
  for pattern in "${concurrency[@]}"; do
    # (grep reads all of ctest's list: with -q it would stop early, and under pipefail ctest's
    # SIGPIPE would read as no match)
    if ! ctest --test-dir "$build-tsan" -N -R "^$pattern" | grep "Test *#" > /dev/null; then
      echo "=== tests/run.sh: tsan: no test matches '^$pattern' (renamed? update tests/run.sh) ===" >&2
      exit 1
    fi
  done
  selection="^($(IFS='|'; echo "${concurrency[*]}"))"
  run_ctest --test-dir "$build-tsan" --output-on-failure -R "$selection" "$@"
  passed
fi
echo "=== tests/run.sh: every stage passed in $SECONDS s (set-up included) ===" >&2
