#!/usr/bin/env bash
# Installs the Debian 12 packages graspplan needs to build and test, only those missing.
# Needs root (or sudo) when something is missing; does nothing when all are present.
# --sanitizers: the Clang 14 toolchain of the sanitizer and fuzzing builds instead.
# --image: what the container image is built with instead (podman, and debootstrap for its base).
# --lint: buf, the protobuf linter (from npm), instead.
set -euo pipefail

packages=(
  build-essential cmake pkg-config
  libeigen3-dev          # linear algebra (public headers of the core)
  coinor-libipopt-dev    # the general NLP solver (with MUMPS)
  liblapack-dev libblas-dev  # Ipopt's pkg-config file links them, its package does not pull them in
  libnlopt-cxx-dev       # SLSQP, an alternative dense NLP solver; Nelder–Mead for the penalty baseline
  liburdfdom-dev         # URDF parsing
  libqhull-dev           # convex hulls: the grasp wrench space of the grasp-quality measure
  libgtest-dev           # unit tests
  libbenchmark-dev       # in-process benchmarks
  libgrpc++-dev protobuf-compiler-grpc libprotobuf-dev protobuf-compiler  # the service
  libspdlog-dev          # graspd's log lines
  libcli11-dev           # command lines of graspd and graspctl
  prometheus-cpp-dev     # graspd's metrics and their /metrics endpoint
  python3-grpcio python3-protobuf  # the independent Python client of the integration tests
  python3-pip python3-venv         # pip install client/python into a venv (the python_package test)
  python3-h2                       # HTTP/2 frames (hyperframe, hpack) written by hand: the hostile-client suite
  openssl                          # certificates made at test time for the TLS tests
  python3-yaml                     # YAML read back: kubectl kustomize's output (manifest test), graspctl's MoveIt grasps
  libssl-dev                       # SHA-256 of inline hand descriptions (libcrypto, already under gRPC)
  librsvg2-bin                     # rsvg-convert: graspctl render --png (and the test of it)
  liborocos-kdl-dev                # KDL: the reference IK of one benchmark (graspplan_ik_bench) only
  libfcl-dev                       # FCL: the reference of the closed-form distances (tests only)
)

# --lint: buf, the protobuf linter of the buf_lint test, which npm has and Debian does not: npm from
# Debian when none is on PATH, then @bufbuild/buf (pinned) when no buf is.
if [ "${1:-}" = "--lint" ]; then
  command -v buf >/dev/null && exit 0
  as_root=()
  if [ "$(id -u)" -ne 0 ]; then
    command -v sudo >/dev/null || { echo "install-deps: need root or sudo to install buf" >&2; exit 1; }
    as_root=(sudo)
  fi
  if ! command -v npm >/dev/null; then
    echo "install-deps: installing npm" >&2
    DEBIAN_FRONTEND=noninteractive "${as_root[@]}" apt-get -o Acquire::Retries=3 update -qq
    DEBIAN_FRONTEND=noninteractive "${as_root[@]}" apt-get -o Acquire::Retries=3 install -y -qq --no-install-recommends npm
  fi
  echo "install-deps: installing buf (npm @bufbuild/buf@1.76.0)" >&2
  "${as_root[@]}" npm install -g --no-fund --no-audit @bufbuild/buf@1.76.0 >&2
  exit 0
fi

recommends=(--no-install-recommends)
optional=()
case "${1:-}" in
  --sanitizers) packages=(clang-14 libclang-rt-14-dev) ;;  # ASan, UBSan, TSan and libFuzzer runtimes
  # No Docker engine or registry needed. With podman's recommended helpers (buildah, fuse-overlayfs,
  # slirp4netns, uidmap, catatonit, ...): the set the image build and its test were run with.
  # kubectl (with its built-in kustomize) renders deploy/k8s for the manifest test; optional: where
  # no apt source offers it the test skips, saying so (Debian's kubernetes-client is kubectl 1.20,
  # whose kustomize v2 cannot render the manifests: no components, no directories in resources).
  --image) packages=(podman debootstrap); optional=(kubectl); recommends=() ;;
  "") ;;
  *) echo "install-deps: unknown option '$1' (--sanitizers, --image, --lint)" >&2; exit 2 ;;
esac

installed() { dpkg-query -W -f='${Status}' "$1" 2>/dev/null | grep -q "install ok installed"; }
missing=()
for p in "${packages[@]}"; do
  installed "$p" || missing+=("$p")
done
# An optional package is installed when an apt source offers it (after the index is updated below).
wanted=()
for p in "${optional[@]}"; do
  installed "$p" || command -v "$p" >/dev/null || wanted+=("$p")
done
[ ${#missing[@]} -eq 0 ] && [ ${#wanted[@]} -eq 0 ] && exit 0

echo "install-deps: installing ${missing[*]} ${wanted[*]}" >&2
as_root=()
if [ "$(id -u)" -ne 0 ]; then
  command -v sudo >/dev/null || { echo "install-deps: need root or sudo to install ${missing[*]} ${wanted[*]}" >&2; exit 1; }
  as_root=(sudo)
fi
export DEBIAN_FRONTEND=noninteractive
"${as_root[@]}" apt-get -o Acquire::Retries=3 update -qq
if [ ${#missing[@]} -gt 0 ]; then
  "${as_root[@]}" apt-get -o Acquire::Retries=3 install -y -qq "${recommends[@]}" "${missing[@]}"
fi
for p in "${wanted[@]}"; do
  if apt-cache policy "$p" 2>/dev/null | grep -q "Candidate: [^(]"; then
    "${as_root[@]}" apt-get -o Acquire::Retries=3 install -y -qq "${recommends[@]}" "$p"
  else
    echo "install-deps: no apt source offers $p; the tests that need it skip" >&2
  fi
done
