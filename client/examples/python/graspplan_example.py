#!/usr/bin/python3
"""A Python client of graspd: plan a grasp, evaluate it, and stream landmark frames.

Uses the stubs the build generates from proto/ (target grasp_python_stubs, into build/proto/python:
`cmake --build build --target grasp_python_stubs`) and Debian's python3-grpcio and python3-protobuf.

usage: graspplan_example.py [--server HOST:PORT] [--stubs DIR] [--landmarks FRAMES.json] [--frames N]

  --server     graspd's address (default localhost:50051)
  --stubs      the generated stubs (default: build/proto/python beside this repository's top)
  --landmarks  a JSON array [frame][21][x, y, z] of MediaPipe world landmarks (m) to stream through
               the built-in hand; without it the stream is skipped
  --frames     how many of the file's frames to stream (default 0: all)

Prints one line per step; exits 0 when the plan is OPTIMAL and every streamed frame was answered.
What to expect from the recorded file (../shared/data/mediapipe/asl_hand_3d.full.json, 325 frames
of ASL hand shapes, 10 ms per frame): about 223 frames OPTIMAL and 102 INCOMPLETE. The INCOMPLETE
ones are shapes with the fingertips curled onto the palm, beyond the BH-3's joint ranges: the budget
ends before any posture within the limits is found (without a budget they answer LIMITS_VIOLATED);
the file's first 50 frames are mostly such shapes (9 OPTIMAL).
"""
import argparse
import json
import os
import sys

here = os.path.dirname(os.path.abspath(__file__))
parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--server", default="localhost:50051")
parser.add_argument("--stubs", default=os.path.join(here, "..", "..", "..", "build", "proto", "python"))
parser.add_argument("--landmarks")
parser.add_argument("--frames", type=int, default=0)
args = parser.parse_args()
sys.path.insert(0, args.stubs)

import grpc  # noqa: E402
from graspplan.v1 import grasp_planner_pb2 as pb  # noqa: E402
from graspplan.v1 import grasp_planner_pb2_grpc as pb_grpc  # noqa: E402


def paper_request():
    """The paper's experiment on the built-in hand: three contacts on a 40 mm sphere's great circle."""
    request = pb.PlanGraspRequest()
    request.hand.hand_id = "bh3"
    for finger, (x, y, z) in (("thumb", (0.0, -0.04, 0.04)), ("middle", (0.034641016151378, 0.02, 0.04)),
                              ("index", (-0.034641016151378, 0.02, 0.04))):
        contact = request.contacts.add(finger=finger)
        contact.position.x, contact.position.y, contact.position.z = x, y, z
    # The human palm, placed so that the mapping starts the robot palm where the paper does.
    palm = request.human.palm_pose
    palm.position.x, palm.position.y, palm.position.z = 0.03958333333333334, -0.023333333333333334, -0.0067
    palm.orientation.x, palm.orientation.w = 0.7071067811865476, 0.7071067811865476
    request.options.scale = 1.2
    return request


channel = grpc.insecure_channel(args.server)
stub = pb_grpc.GraspPlannerServiceStub(channel)

# 1. PlanGrasp: the palm pose and joints that put the fingertips on the contacts, DXT maximal.
answer = stub.PlanGrasp(paper_request(), timeout=30)
print("plan: %s, DXT %.6f (start %.6f), palm at (%.4f, %.4f, %.4f) m, %d starts, %d iterations" % (
    pb.PlanStatus.Name(answer.status), answer.dexterity, answer.initial_dexterity, answer.palm_pose.position.x,
    answer.palm_pose.position.y, answer.palm_pose.position.z, answer.stats.starts, answer.stats.iterations))
for f in answer.fingers:
    print("  %-6s residual %.2e m, reached %s" % (f.name, f.residual, f.reached))
ok = answer.status == pb.PLAN_STATUS_OPTIMAL

# 2. EvaluateDexterity of the answer's joints: the same DXT, every joint within limits.
evaluate = pb.EvaluateDexterityRequest()
evaluate.hand.hand_id = "bh3"
for j in answer.joints:
    evaluate.joints.add(name=j.name, position=j.position)
evaluated = stub.EvaluateDexterity(evaluate, timeout=10)
print("evaluate: DXT %.6f, within limits %s, limiting joint %s" % (evaluated.dexterity, evaluated.within_limits,
                                                                  evaluated.limiting_joint))
ok = ok and abs(evaluated.dexterity - answer.dexterity) < 1e-12 and evaluated.within_limits

# 3. StreamPlanGrasp: landmark frames in, one answer per planned frame out (lock step here: the next
# frame is sent once the previous one is answered, so none is skipped).
if args.landmarks:
    frames = json.load(open(args.landmarks))
    if args.frames > 0:
        frames = frames[:args.frames]

    def requests():
        for landmarks in frames:
            frame = pb.PlanGraspRequest()
            frame.hand.hand_id = "bh3"
            for x, y, z in landmarks:
                frame.human.landmarks.add(x=x, y=y, z=z)
            frame.options.time_budget.FromMilliseconds(10)  # 100 Hz teleoperation
            yield frame
            answered.wait()
            answered.clear()

    import threading
    answered = threading.Event()
    counts = {}
    received = 0
    for response in stub.StreamPlanGrasp(requests(), timeout=120):
        received += 1
        status = "error %d" % response.error.code if response.HasField("error") else pb.PlanStatus.Name(response.status)
        counts[status] = counts.get(status, 0) + 1
        answered.set()
    print("stream: %d frames sent, %d answered: %s" % (len(frames), received, ", ".join(
        "%s %d" % kv for kv in sorted(counts.items()))))
    if set(counts) - {"PLAN_STATUS_OPTIMAL"}:
        print("  (not OPTIMAL: hand shapes the BH-3 cannot take within its joint limits, or not within 10 ms)")
    ok = ok and received == len(frames)

sys.exit(0 if ok else 1)
