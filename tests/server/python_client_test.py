#!/usr/bin/python3
"""A second, independent client of graspd: Python grpcio with stubs generated from the same proto.

Starts graspd on a free loopback port, plans the paper scenario and evaluates its answer over
grpcio, asks graspctl (the C++ client) for the same plan, and checks that both agree; lists the
services through server reflection; stops graspd with SIGTERM and checks it exits 0.

usage: python_client_test.py GRASPD GRASPCTL STUBS_DIR REQUEST_JSON
"""
import json
import os
import signal
import subprocess
import sys
import tempfile
import time

graspd, graspctl, stubs, request_file = sys.argv[1:5]
sys.path.insert(0, stubs)

import importlib.util  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import bh3_reference  # noqa: E402

import grpc  # noqa: E402
from google.protobuf import json_format  # noqa: E402
from graspplan.v1 import grasp_planner_pb2 as pb  # noqa: E402
from graspplan.v1 import grasp_planner_pb2_grpc as pb_grpc  # noqa: E402


def load(relative):
    """The health and reflection messages live under a `grpc` folder, which the grpcio package
    shadows on import, so they are loaded from their files (they import nothing of ours)."""
    path = os.path.join(stubs, relative)
    spec = importlib.util.spec_from_file_location(os.path.basename(path)[:-3], path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


health_pb2 = load("grpc/health/v1/health_pb2.py")
reflection_pb2 = load("grpc/reflection/v1alpha/reflection_pb2.py")

failures = []
passes = []


def check(condition, what):
    print(("ok   " if condition else "FAIL ") + what)
    (passes if condition else failures).append(what)


workdir = tempfile.mkdtemp(prefix="graspd-py-")
port_file = os.path.join(workdir, "port")
log = open(os.path.join(workdir, "stderr"), "w")
server = subprocess.Popen([graspd, "--listen", "127.0.0.1:0", "--port-file", port_file], stderr=log)
try:
    deadline = time.monotonic() + 30
    while not os.path.exists(port_file) and time.monotonic() < deadline and server.poll() is None:
        time.sleep(0.01)
    port = int(open(port_file).read())
    address = "127.0.0.1:%d" % port
    channel = grpc.insecure_channel(address)
    grpc.channel_ready_future(channel).result(timeout=10)

    health_check = channel.unary_unary("/grpc.health.v1.Health/Check",
                                       request_serializer=health_pb2.HealthCheckRequest.SerializeToString,
                                       response_deserializer=health_pb2.HealthCheckResponse.FromString)
    health = health_check(health_pb2.HealthCheckRequest(), timeout=10)
    check(health.status == health_pb2.HealthCheckResponse.SERVING, "health SERVING")

    stub = pb_grpc.GraspPlannerServiceStub(channel)
    request = json_format.Parse(open(request_file).read(), pb.PlanGraspRequest())
    answer, call = stub.PlanGrasp.with_call(request, timeout=60, metadata=[("x-request-id", "python-1")])
    check(answer.status == pb.PLAN_STATUS_OPTIMAL, "paper scenario OPTIMAL (%s)" % answer.message)
    check(dict(call.initial_metadata()).get("x-request-id") == "python-1", "x-request-id echoed")
    check(all(f.reached and f.residual <= 1e-6 for f in answer.fingers), "every fingertip on its contact")
    check(all(j.lower <= j.position <= j.upper for j in answer.joints), "every joint within limits")
    problems = bh3_reference.check_answer(request, answer)
    check(not problems, "by the independent bh3 reference (bh3_reference.py): contacts, limits, DXT %s" % problems)

    evaluate = pb.EvaluateDexterityRequest(hand=pb.HandSource(hand_id="bh3"))
    for j in answer.joints:
        evaluate.joints.add(name=j.name, position=j.position)
    evaluated = stub.EvaluateDexterity(evaluate, timeout=10)
    check(evaluated.dexterity == answer.dexterity, "evaluate gives back the plan's DXT (%r)" % evaluated.dexterity)

    # The C++ client, on the same server and request, must get the same answer.
    out = subprocess.run([graspctl, "--server", address, "plan", request_file], capture_output=True, text=True,
                         timeout=120)
    check(out.returncode == 0, "graspctl plan exit 0 (%s)" % out.stderr.strip())
    cpp = json_format.Parse(out.stdout, pb.PlanGraspResponse())
    check(cpp.status == answer.status, "same status")
    check(cpp.dexterity == answer.dexterity, "same DXT: %r vs %r" % (cpp.dexterity, answer.dexterity))
    check([(j.name, j.position) for j in cpp.joints] == [(j.name, j.position) for j in answer.joints],
          "same joint angles")
    check(cpp.palm_pose == answer.palm_pose, "same palm pose")

    try:
        stub.PlanGrasp(pb.PlanGraspRequest(), timeout=10)
        check(False, "an empty request is rejected")
    except grpc.RpcError as e:
        check(e.code() == grpc.StatusCode.INVALID_ARGUMENT and e.details().startswith("hand: missing"),
              "empty request: INVALID_ARGUMENT naming the field (%s)" % e.details())

    reflection = channel.stream_stream(
        "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo",
        request_serializer=reflection_pb2.ServerReflectionRequest.SerializeToString,
        response_deserializer=reflection_pb2.ServerReflectionResponse.FromString)
    replies = reflection(iter([reflection_pb2.ServerReflectionRequest(list_services="")]), timeout=10)
    services = [s.name for r in replies for s in r.list_services_response.service]
    check("graspplan.v1.GraspPlannerService" in services and "grpc.health.v1.Health" in services,
          "reflection lists the services: %s" % services)
    channel.close()
finally:
    server.send_signal(signal.SIGTERM)
    try:
        code = server.wait(timeout=30)
    except subprocess.TimeoutExpired:
        server.kill()
        code = None
    check(code == 0, "graspd exits 0 on SIGTERM (%r)" % code)
    log.close()

print("%d passed, %d failed" % (len(passes), len(failures)))
sys.exit(1 if failures else 0)
