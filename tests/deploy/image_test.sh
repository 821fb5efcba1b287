#!/usr/bin/env bash
# The container image end to end, without a container runtime: builds it with deploy/build-image.sh
# (podman's layer cache makes a rebuild fast), mounts a container made from it, and runs graspd from
# the image's root as its non-root user (chroot), as PID 1 of its own PID namespace (unshare) like a
# container runtime would, with /proc and /dev mounted in a private mount namespace. Then, from
# outside, the host's graspctl checks health and plans the paper scenario; and it checks the image:
# its config (user, ports, entrypoint, healthcheck), the process's uid, every library of graspd and
# graspctl found inside, no -dev package, compiler or cmake, nothing of the shared folder, and that
# SIGTERM stops graspd (PID 1) with exit code 0 in time.
#
# Usage: image_test.sh --graspctl PATH --source DIR [--shared DIR] [--image NAME]
# Exit codes: 0 pass, 1 fail, 77 skipped (no podman, or not root: podman mount and chroot need root).
set -euo pipefail

graspctl=""
src=""
shared=""
image=localhost/graspplan/graspd:ctest
while [ $# -gt 0 ]; do
  case "$1" in
    --graspctl) graspctl="$2"; shift 2 ;;
    --source) src="$2"; shift 2 ;;
    --shared) shared="$2"; shift 2 ;;
    --image) image="$2"; shift 2 ;;
    *) echo "image_test: unknown argument '$1'" >&2; exit 2 ;;
  esac
done
if [ ! -x "$graspctl" ] || [ ! -d "$src" ]; then
  echo "usage: $0 --graspctl PATH --source DIR [--shared DIR] [--image NAME]" >&2
  exit 2
fi

if ! command -v podman >/dev/null; then
  echo "image_test: SKIPPED: podman is not installed (apt-get install podman to run this test)"
  exit 77
fi
if [ "$(id -u)" -ne 0 ]; then
  echo "image_test: SKIPPED: needs root (podman mount, chroot, unshare)"
  exit 77
fi
for tool in unshare chroot timeout; do
  command -v "$tool" >/dev/null || { echo "image_test: SKIPPED: $tool not found"; exit 77; }
done
python=/usr/bin/python3
[ -x "$python" ] || python="$(command -v python3)"

uid=10001
work="$(mktemp -d "${TMPDIR:-/tmp}/graspplan-image-test.XXXXXX")"
container=""
mnt=""
upid=""     # unshare, our child; graspd is its child (PID 1 of the new PID namespace)
gpid=""     # graspd's PID as seen here
failures=0

say() { echo "image_test: $*"; }
fail() { echo "image_test: FAIL: $*"; failures=$((failures + 1)); }
die() { echo "image_test: FAIL: $*"; exit 1; }

# Waits up to $1 seconds for process $2 to end.
wait_gone() {
  local deadline=$((SECONDS + $1))
  while kill -0 "$2" 2>/dev/null; do
    [ "$SECONDS" -lt "$deadline" ] || return 1
    sleep 0.1
  done
}

cleanup() {
  local rc=$?
  set +e
  if [ -n "$gpid" ] && kill -0 "$gpid" 2>/dev/null; then
    kill -TERM "$gpid"
    wait_gone 10 "$gpid" || kill -KILL "$gpid"
  fi
  if [ -n "$upid" ] && kill -0 "$upid" 2>/dev/null; then
    kill -KILL "$upid"
    wait_gone 5 "$upid"
  fi
  if [ -n "$container" ]; then
    timeout 60 podman umount "$container" >/dev/null
    timeout 60 podman rm -f "$container" >/dev/null
  fi
  rm -rf "$work"
  exit "$rc"
}
trap cleanup EXIT
trap 'exit 1' INT TERM

# --- the image ------------------------------------------------------------------------------------
say "building $image with deploy/build-image.sh"
start=$SECONDS
if ! timeout 3000 "$src/deploy/build-image.sh" --tag "$image" > "$work/build.log" 2>&1; then
  tail -n 60 "$work/build.log"
  die "deploy/build-image.sh failed (log above)"
fi
tail -n 1 "$work/build.log"
say "image built in $((SECONDS - start)) s"

podman image inspect "$image" > "$work/inspect.json"
"$python" - "$work/inspect.json" <<'EOF' || fail "image config"
import json, sys
image = json.load(open(sys.argv[1]))[0]
c = image["Config"]
problems = []
def want(what, got, expected):
    if got != expected:
        problems.append(f"{what}: {got!r}, expected {expected!r}")
want("User", c.get("User"), "10001:10001")
want("Entrypoint", c.get("Entrypoint"), ["/usr/local/bin/graspd"])
want("Cmd", c.get("Cmd"), ["--listen", "0.0.0.0:50051", "--metrics-listen", "0.0.0.0:9464"])
want("ExposedPorts", sorted(c.get("ExposedPorts") or {}), ["50051/tcp", "9464/tcp"])
hc = (image.get("Healthcheck") or c.get("Healthcheck") or {}).get("Test") or []  # podman: top level
want("Healthcheck", hc[1:], ["/usr/local/bin/graspctl", "--server", "127.0.0.1:50051", "--timeout", "2", "health"])
labels = c.get("Labels") or {}
for k in ("org.opencontainers.image.title", "org.opencontainers.image.version", "org.opencontainers.image.revision"):
    if not labels.get(k):
        problems.append(f"label {k} missing")
for p in problems:
    print("image_test:   " + p)
sys.exit(1 if problems else 0)
EOF

# No healthcheck timer: this container is never started (and there may be no systemd).
container="$(timeout 60 podman create --no-healthcheck --name "graspplan-image-test-$$" "$image")"
mnt="$(timeout 60 podman mount "$container")"
[ -x "$mnt/usr/local/bin/graspd" ] || die "no /usr/local/bin/graspd in the image"
# Runs a command from the image's root as its user, as PID 1 of a new PID namespace (killed with
# unshare), with /proc and /dev mounted in a private mount namespace (gone with the process).
in_image=(unshare --pid --fork --kill-child --mount "--mount-proc=$mnt/proc"
          sh -c "mount --bind /dev \"\$0/dev\" && exec chroot --userspec=$uid:$uid \"\$0\" \"\$@\"" "$mnt")

# --- static checks of the root file system ---------------------------------------------------------
for bin in graspd graspctl; do
  if ! timeout 60 "${in_image[@]}" /usr/bin/ldd "/usr/local/bin/$bin" > "$work/ldd.$bin" 2>&1; then
    cat "$work/ldd.$bin"; fail "ldd $bin inside the image failed"
  elif grep -q 'not found' "$work/ldd.$bin"; then
    grep 'not found' "$work/ldd.$bin"; fail "libraries of $bin missing in the image"
  else
    say "ldd $bin: $(grep -c '=>' "$work/ldd.$bin") libraries, all found"
  fi
done

# shellcheck disable=SC2016  # dpkg-query's format, not the shell's
chroot "$mnt" dpkg-query -W -f='${Package}\n' > "$work/packages"
say "$(wc -l < "$work/packages") Debian packages in the image"
build_packages='-dev$|^(gcc|g\+\+|cpp|gfortran|clang|llvm)(-[0-9]+)?$|^(binutils.*|cmake|cmake-data|make|build-essential|pkgconf|pkg-config|protobuf-compiler.*|dpkg-dev)$'
if grep -E -- "$build_packages" "$work/packages"; then
  fail "build packages (above) in the runtime image"
fi
for f in usr/bin/cc usr/bin/c++ usr/bin/gcc usr/bin/g++ usr/bin/ld usr/bin/as usr/bin/make usr/bin/cmake \
         usr/bin/protoc usr/bin/clang usr/include/grpcpp usr/include/eigen3 src build out; do
  if [ -e "$mnt/$f" ] || [ -L "$mnt/$f" ]; then fail "/$f is in the runtime image"; fi
done
headers="$(find "$mnt/usr/include" "$mnt/usr/local/include" -name '*.h' 2>/dev/null | wc -l)"
[ "$headers" -eq 0 ] || fail "$headers C headers in the runtime image"

# Nothing of the shared (licensed) folder: no file with the same content, no URDF at all.
find "$mnt" -xdev -type f -printf '%s\t%p\n' > "$work/files"
if [ -n "$shared" ] && [ -d "$shared" ]; then
  checked=0
  while IFS= read -r -d '' f; do
    size="$(stat -c %s "$f")"
    [ "$size" -gt 0 ] || continue
    checked=$((checked + 1))
    while IFS= read -r candidate; do
      if cmp -s "$f" "$candidate"; then fail "${candidate#"$mnt"} in the image is ${f#"$shared"/} of the shared folder"; fi
    done < <(awk -F '\t' -v s="$size" '$1 == s { print $2 }' "$work/files")
  done < <(find "$shared" -type f -print0)
  say "none of the shared folder's $checked files is in the image"
else
  say "no shared folder given: its content not checked"
fi
urdfs="$(grep -ciE '\.(urdf|xacro)$' "$work/files" || true)"
[ "$urdfs" -eq 0 ] || fail "$urdfs URDF files in the image"

# --- graspd from the image, as its user, PID 1 of its namespace ------------------------------------
rm -f "$mnt/tmp/graspd.port"
"${in_image[@]}" /usr/local/bin/graspd --listen 127.0.0.1:0 --port-file /tmp/graspd.port --shutdown-grace 5 \
  > "$work/graspd.log" 2>&1 &
upid=$!
deadline=$((SECONDS + 30))
port=""
while [ -z "$port" ]; do
  if ! kill -0 "$upid" 2>/dev/null; then cat "$work/graspd.log"; upid=""; die "graspd exited at start-up"; fi
  [ "$SECONDS" -lt "$deadline" ] || { cat "$work/graspd.log"; die "graspd did not serve within 30 s"; }
  if [ -z "$gpid" ]; then
    child="$(cat "/proc/$upid/task/$upid/children" 2>/dev/null || true)"
    child="${child%% *}"
    if [ -n "$child" ] && [ "$(cat "/proc/$child/comm" 2>/dev/null)" = graspd ]; then gpid="$child"; fi
  fi
  if [ -n "$gpid" ] && [ -s "$mnt/tmp/graspd.port" ]; then port="$(tr -d '[:space:]' < "$mnt/tmp/graspd.port")"; fi
  sleep 0.1
done
server="127.0.0.1:$port"
say "graspd (pid $gpid here) serving on $server"

uids="$(awk '/^Uid:/ { print $2, $3, $4, $5 }' "/proc/$gpid/status")"
gids="$(awk '/^Gid:/ { print $2, $3, $4, $5 }' "/proc/$gpid/status")"
nspid="$(awk '/^NSpid:/ { print $NF }' "/proc/$gpid/status")"
[ "$uids" = "$uid $uid $uid $uid" ] || fail "graspd runs with uids '$uids', expected $uid"
[ "$gids" = "$uid $uid $uid $uid" ] || fail "graspd runs with gids '$gids', expected $uid"
[ "$nspid" = 1 ] || fail "graspd is pid '$nspid' in its namespace, expected 1"
say "graspd runs as uid/gid $uid, pid $nspid in its PID namespace"

if out="$(timeout 30 "$graspctl" --server "$server" --timeout 5 health 2>&1)" && grep -q '"SERVING"' <<< "$out"; then
  say "health (host graspctl): SERVING"
else
  echo "$out"; fail "health check from outside"
fi
# The image's HEALTHCHECK command, from inside, as the image's user.
if out="$(timeout 30 "${in_image[@]}" /usr/local/bin/graspctl --server "$server" --timeout 2 health 2>&1)"; then
  say "health (the image's graspctl, inside): exit 0"
else
  echo "$out"; fail "the image's healthcheck command"
fi

# The paper scenario with the default solver, and with Ipopt and SLSQP (their libraries load too).
check_plan() {  # solver-name request-file
  local out="$work/plan.$1.json" rc=0
  timeout 60 "$graspctl" --server "$server" --timeout 30 plan "$2" > "$out" 2> "$work/plan.$1.err" || rc=$?
  if [ "$rc" -ne 0 ]; then
    cat "$out" "$work/plan.$1.err"; fail "plan ($1): graspctl exit code $rc"; return
  fi
  "$python" - "$out" "$1" <<'EOF' || fail "plan ($1): the answer"
import json, math, sys
r = json.load(open(sys.argv[1]))
problems = []
if r.get("status") != "PLAN_STATUS_OPTIMAL":
    problems.append(f"status {r.get('status')}")
joints = r.get("joints") or []
if len(joints) < 3 or not all(isinstance(j.get("position", 0.0), (int, float)) and math.isfinite(j.get("position", 0.0)) for j in joints):
    problems.append(f"joint angles: {joints!r}")
dxt = r.get("dexterity", float("nan"))
if not abs(dxt - 0.688114) < 1e-3:
    problems.append(f"dexterity {dxt}, expected 0.688114 (the paper scenario)")
if not all(f.get("reached") for f in r.get("fingers") or [{}]):
    problems.append("a finger not reached")
for p in problems:
    print("image_test:   " + p)
if not problems:
    print(f"image_test: plan ({sys.argv[2]}): OPTIMAL, DXT {dxt:.6f}, {len(joints)} joint angles, solver {r['stats']['solver']}")
sys.exit(1 if problems else 0)
EOF
}
request="$src/tests/data/paper_sphere.request.json"
check_plan auto "$request"
for solver in IPOPT SLSQP; do
  "$python" - "$request" "$solver" > "$work/request.$solver.json" <<'EOF'
import json, sys
r = json.load(open(sys.argv[1]))
r.setdefault("options", {})["solver"] = "SOLVER_" + sys.argv[2]
json.dump(r, sys.stdout)
EOF
  check_plan "$solver" "$work/request.$solver.json"
done

# --- SIGTERM to PID 1: drains and exits 0 ----------------------------------------------------------
start_ns="$(date +%s%N)"
kill -TERM "$gpid"
if wait_gone 15 "$upid"; then
  rc=0; wait "$upid" || rc=$?
  upid=""; gpid=""
  ms=$((($(date +%s%N) - start_ns) / 1000000))
  if [ "$rc" -eq 0 ]; then say "SIGTERM: graspd (PID 1 of its namespace) drained and exited 0 in $ms ms"; else tail -n 5 "$work/graspd.log"; fail "SIGTERM: graspd exited $rc"; fi
else
  fail "SIGTERM: graspd still running after 15 s"
fi

if [ "$failures" -ne 0 ]; then
  echo "--- graspd's log ---"; tail -n 20 "$work/graspd.log"
  die "$failures check(s) failed"
fi
say "PASS"
