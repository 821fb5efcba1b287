#!/usr/bin/env bash
# Regenerates the binary request seeds tests/fuzz/corpus/requests/*.bin from the JSON requests in
# tests/fuzz/seeds/requests/ (see make_corpus.cc for the naming and the "@<file>" URDF references
# into tests/fuzz/corpus/urdf/). Existing seeds of the same name are overwritten, others (the
# regression_* inputs of found bugs) are left alone. The URDF seeds are committed as written.
#
#   tests/fuzz/make_corpus.sh [BUILD_DIR]     (default: build/ in the repository; any configured build)
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
src=$(cd "$here/../.." && pwd)
build=${1:-$src/build}
cmake --build "$build" -j "${JOBS:-2}" --target fuzz_make_corpus
tool=$(find "$build/tests/fuzz" -maxdepth 1 -name fuzz_make_corpus -type f | head -n 1)
"$tool" "$here/seeds/requests" "$here/corpus/urdf" "$here/corpus/requests"
