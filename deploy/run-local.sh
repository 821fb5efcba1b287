#!/usr/bin/env bash
# Runs graspd with its built-in bh3 hand on a fresh Debian 12 machine: installs missing packages,
# configures and builds graspd and graspctl, then starts the server in the foreground.
# Usage: deploy/run-local.sh [graspd flags...]   (default --listen 0.0.0.0:50051; see --help)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${GRASP_BUILD_DIR:-$root/build}"

"$root/deploy/install-deps.sh"
cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$build" -j "$(nproc)" --target graspd graspctl
exec "$build/server/graspd" "$@"
