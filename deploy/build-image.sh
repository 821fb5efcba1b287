#!/usr/bin/env bash
# Builds the graspd container image (deploy/Dockerfile) with podman, on a Debian 12 machine without
# a Docker engine: installs podman and debootstrap with apt-get when missing (install-deps.sh --image).
#
# The base image (Debian 12), in this order: --base IMAGE; else a local
# docker.io/library/debian:bookworm-slim; else a local localhost/graspplan-base:bookworm made
# earlier by this script; else a pull of docker.io/library/debian:bookworm-slim (bounded by
# --pull-timeout); else one made here with debootstrap --variant=minbase from --mirror and imported
# as localhost/graspplan-base:bookworm.
#
# Usage: deploy/build-image.sh [--tag IMAGE] [--base IMAGE] [--jobs N] [--mirror URL]
#                              [--pull-timeout SECONDS] [--rebuild-base] [--no-cache]
#   --tag IMAGE     the image name (default localhost/graspplan/graspd:latest, also tagged with the
#                   git short hash, "-dirty" when the working tree has changes)
#   --base IMAGE    the base image of both stages (must be Debian 12 with apt)
#   --jobs N        parallel compile jobs inside the build (default 2)
#   --rebuild-base  make localhost/graspplan-base:bookworm again with debootstrap
#   --no-cache      build every layer again (podman build --no-cache)
# Layers are cached: a rebuild with unchanged sources takes seconds.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"

slim=docker.io/library/debian:bookworm-slim
local_base=localhost/graspplan-base:bookworm
name=localhost/graspplan/graspd
tag=""
base=""
jobs=2
mirror="${DEBIAN_MIRROR:-http://deb.debian.org/debian}"
pull_timeout=30
rebuild_base=0
cache_args=()

usage() { sed -n '2,/^set -euo/{/^set -euo/d;s/^# \{0,1\}//;p}' "${BASH_SOURCE[0]}"; }
while [ $# -gt 0 ]; do
  case "$1" in
    --tag) tag="$2"; shift 2 ;;
    --base) base="$2"; shift 2 ;;
    --jobs) jobs="$2"; shift 2 ;;
    --mirror) mirror="$2"; shift 2 ;;
    --pull-timeout) pull_timeout="$2"; shift 2 ;;
    --rebuild-base) rebuild_base=1; shift ;;
    --no-cache) cache_args=(--no-cache); shift ;;
    -h|--help) usage; exit 0 ;;
    *) echo "build-image: unknown argument '$1'" >&2; usage >&2; exit 2 ;;
  esac
done

say() { echo "build-image: [${SECONDS}s] $*" >&2; }

as_root=()
if [ "$(id -u)" -ne 0 ]; then
  command -v sudo >/dev/null || { say "need root or sudo"; exit 1; }
  as_root=(sudo)
fi

# podman and debootstrap, when missing (apt-get; root or sudo).
"$root/deploy/install-deps.sh" --image

workdir=""
cleanup() { if [ -n "$workdir" ]; then "${as_root[@]}" rm -rf --one-file-system "$workdir"; fi; }
trap cleanup EXIT

# Debian 12 minbase with debootstrap, imported as $local_base.
make_base() {
  workdir="$(mktemp -d "${TMPDIR:-/tmp}/graspplan-base.XXXXXX")"
  local rootfs="$workdir/rootfs"
  say "making $local_base with debootstrap from $mirror"
  # A mirror that fails for a moment (a refused or dropped connection) gets three tries, 10 s and
  # 30 s apart, each from an empty root.
  local attempt
  for attempt in 1 2 3; do
    "${as_root[@]}" rm -rf --one-file-system "$rootfs"
    if "${as_root[@]}" debootstrap --variant=minbase bookworm "$rootfs" "$mirror" > "$workdir/debootstrap.log" 2>&1; then
      break
    fi
    tail -n 30 "$workdir/debootstrap.log" >&2
    if [ "$attempt" = 3 ]; then say "debootstrap failed 3 times"; exit 1; fi
    say "debootstrap failed (try $attempt of 3); again in $((attempt == 1 ? 10 : 30)) s"
    sleep $((attempt == 1 ? 10 : 30))
  done
  # Updates and security fixes like the official image; no package caches or lists in the base.
  local security="${mirror%/debian}/debian-security"
  [ "$security" = "$mirror/debian-security" ] && security=http://deb.debian.org/debian-security
  printf '%s\n' "deb $mirror bookworm main" "deb $mirror bookworm-updates main" \
    "deb $security bookworm-security main" | "${as_root[@]}" tee "$rootfs/etc/apt/sources.list" >/dev/null
  # Slim like debian:bookworm-slim: no documentation (but the copyright files), manual pages or
  # translations, now and for every package installed later.
  printf '%s\n' 'path-exclude /usr/share/doc/*' 'path-include /usr/share/doc/*/copyright' \
    'path-exclude /usr/share/man/*' 'path-exclude /usr/share/info/*' 'path-exclude /usr/share/locale/*' \
    'path-include /usr/share/locale/locale.alias' 'path-exclude /usr/share/lintian/*' \
    | "${as_root[@]}" tee "$rootfs/etc/dpkg/dpkg.cfg.d/graspplan-slim" >/dev/null
  local d
  for d in doc man info lintian locale; do
    [ -d "$rootfs/usr/share/$d" ] || continue
    if [ "$d" = doc ]; then
      "${as_root[@]}" find "$rootfs/usr/share/doc" -mindepth 1 ! -type d ! -name copyright -delete
    else
      "${as_root[@]}" find "$rootfs/usr/share/$d" -mindepth 1 -maxdepth 1 ! -name locale.alias -exec rm -rf {} +
    fi
  done
  "${as_root[@]}" find "$rootfs/var/cache/apt/archives" "$rootfs/var/lib/apt/lists" -type f -delete
  "${as_root[@]}" rm -rf "$rootfs/var/cache/apt/"*.bin "$rootfs/var/log/"*.log "$rootfs/var/log/apt/"*
  # /dev, /proc, /sys, /run and /tmp as empty directories: the container runtime provides them.
  "${as_root[@]}" tar -C "$rootfs" --numeric-owner --exclude='./dev/*' --exclude='./proc/*' \
      --exclude='./sys/*' --exclude='./run/*' --exclude='./tmp/*' -c . \
    | podman import --change 'CMD ["/bin/bash"]' \
        --message "debootstrap --variant=minbase bookworm $mirror" - "$local_base" >/dev/null
  "${as_root[@]}" rm -rf --one-file-system "$workdir"
  workdir=""
}

if [ -z "$base" ]; then
  if [ "$rebuild_base" -eq 1 ]; then
    make_base; base="$local_base"
  elif podman image exists "$slim"; then
    base="$slim"
  elif podman image exists "$local_base"; then
    base="$local_base"
  else
    say "pulling $slim (at most ${pull_timeout}s)"
    if timeout "$pull_timeout" podman pull -q "$slim" >/dev/null 2>&1; then
      base="$slim"
    else
      say "no registry: making the base image here"
      make_base; base="$local_base"
    fi
  fi
elif ! podman image exists "$base"; then
  timeout "$pull_timeout" podman pull -q "$base" >/dev/null || { say "base image '$base' not found"; exit 1; }
fi
say "base image $base"

version="$(sed -n 's/^project(graspplan VERSION \([0-9.]*\).*/\1/p' "$root/CMakeLists.txt")"
vcs_ref=unknown
tags=()
if git -C "$root" rev-parse --git-dir >/dev/null 2>&1; then
  vcs_ref="$(git -C "$root" rev-parse --short HEAD)"
  [ -z "$(git -C "$root" status --porcelain 2>/dev/null)" ] || vcs_ref="$vcs_ref-dirty"
fi
if [ -n "$tag" ]; then
  tags=("$tag")
else
  tags=("$name:latest")
  [ "$vcs_ref" = unknown ] || tags+=("$name:$vcs_ref")
fi
tag_args=()
for t in "${tags[@]}"; do tag_args+=(--tag "$t"); done

# --format docker: OCI image configs have no HEALTHCHECK; chroot isolation: no container runtime.
podman build --isolation chroot --format docker --layers "${cache_args[@]}" \
  --file "$root/deploy/Dockerfile" \
  --build-arg "BASE_IMAGE=$base" --build-arg "BUILD_JOBS=$jobs" \
  --build-arg "VERSION=${version:-unknown}" --build-arg "VCS_REF=$vcs_ref" \
  "${tag_args[@]}" "$root"

size="$(podman image inspect --format '{{.Size}}' "${tags[0]}")"
say "built ${tags[*]}: $((size / 1000000)) MB ($size bytes)"
