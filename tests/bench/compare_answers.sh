#!/usr/bin/env bash
# Two builds' answers compared to the bit: each build's graspplan_answer_digest prints every answer
# of the same fixed requests (status, DXT and bound as hex floats, hashes of the pose, variables,
# alternatives and message, the solver's counts); the lines that differ are printed, and the exit
# code is 1 when any does. For changes meant to keep every answer (refactorings).
# Usage: tests/bench/compare_answers.sh BUILD_A BUILD_B [CASES_PER_VARIANT (default 4)]
set -euo pipefail
a="$1"
b="$2"
n="${3:-4}"
dir="$(mktemp -d)"
trap 'rm -rf "$dir"' EXIT
"$a/tests/bench/graspplan_answer_digest" "$n" > "$dir/A" &
"$b/tests/bench/graspplan_answer_digest" "$n" > "$dir/B"
wait
echo "A $a, B $b: $(wc -l < "$dir/A") and $(wc -l < "$dir/B") answers, $n cases per variant"
if diff "$dir/A" "$dir/B" > "$dir/diff"; then
  echo "identical"
else
  cat "$dir/diff"
  echo "$(grep -c '^<' "$dir/diff") answers differ"
  exit 1
fi
