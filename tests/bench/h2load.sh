#!/usr/bin/env bash
# Cross-checks graspbench with an independent HTTP/2 load tool, h2load (Debian nghttp2-client):
# the paper-scenario PlanGrasp request framed for gRPC by hand (1 flag byte, 4-byte big-endian
# length, the serialized message), sent by N clients one stream at a time.
# Usage: tests/bench/h2load.sh [SERVER] [CLIENTS] [REQUESTS]   (graspd must be running there)
# h2load sees HTTP status only: gRPC errors travel in trailers, so check graspd's log for codes.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
build="${GRASP_BUILD_DIR:-$root/build}"
server="${1:-127.0.0.1:50571}"
clients="${2:-16}"
requests="${3:-1000}"
if ! command -v h2load >/dev/null; then
  as_root=(); [ "$(id -u)" -ne 0 ] && as_root=(sudo)
  DEBIAN_FRONTEND=noninteractive "${as_root[@]}" apt-get install -y -qq --no-install-recommends nghttp2-client
fi
body="$(mktemp)"
trap 'rm -f "$body"' EXIT
/usr/bin/python3 - "$build/proto/python" "$root/tests/data/paper_sphere.request.json" "$body" <<'PY'
import struct, sys
sys.path.insert(0, sys.argv[1])
from google.protobuf import json_format
from graspplan.v1 import grasp_planner_pb2 as pb
message = json_format.Parse(open(sys.argv[2]).read(), pb.PlanGraspRequest()).SerializeToString()
open(sys.argv[3], "wb").write(b"\x00" + struct.pack(">I", len(message)) + message)
PY
h2load -n "$requests" -c "$clients" -m 1 -d "$body" \
  -H 'content-type: application/grpc' -H 'te: trailers' \
  "http://$server/graspplan.v1.GraspPlannerService/PlanGrasp"
