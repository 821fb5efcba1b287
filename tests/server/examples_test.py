#!/usr/bin/python3
"""The client examples (client/examples/) against a real graspd on loopback.

Modes:
  python  client/examples/python/graspplan_example.py on the stubs the build generated: plan,
          evaluate, and a stream of recorded MediaPipe frames; exit 0 and its report lines.
  cpp     cmake --install of this build into a fresh prefix, then client/examples/cpp configured
          with find_package(graspplan) against that prefix alone, built, and run against the
          installed graspd: exit 0 (OPTIMAL, and the answer checked by the core library in the
          example's own process). The prefix holds what the install promises (binaries, headers,
          libraries, the .proto files, the CMake package files).

usage: examples_test.py python GRASPD SOURCE_DIR STUBS_DIR LANDMARKS_JSON
       examples_test.py cpp BUILD_DIR SOURCE_DIR WORK_DIR
"""
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time

failures = []


def check(condition, what):
    print(("ok   " if condition else "FAIL ") + what)
    if not condition:
        failures.append(what)


def start_graspd(graspd, workdir):
    port_file = os.path.join(workdir, "port")
    log = open(os.path.join(workdir, "graspd.stderr"), "w")
    server = subprocess.Popen([graspd, "--listen", "127.0.0.1:0", "--port-file", port_file], stderr=log)
    deadline = time.monotonic() + 30
    while not os.path.exists(port_file) and time.monotonic() < deadline and server.poll() is None:
        time.sleep(0.01)
    return server, "127.0.0.1:%d" % int(open(port_file).read())


def run(args, **kwargs):
    print("$ " + " ".join(args))
    r = subprocess.run(args, capture_output=True, text=True, **kwargs)
    if r.returncode != 0:
        print(r.stdout[-3000:] + r.stderr[-3000:])
    return r


mode = sys.argv[1]
if mode == "python":
    graspd, source_dir, stubs, landmarks = sys.argv[2:6]
    workdir = tempfile.mkdtemp(prefix="graspplan-example-py-")
    server, address = start_graspd(graspd, workdir)
    try:
        r = run(["/usr/bin/python3", os.path.join(source_dir, "client/examples/python/graspplan_example.py"),
                 "--server", address, "--stubs", stubs, "--landmarks", landmarks, "--frames", "40"], timeout=300)
        print(r.stdout)
        check(r.returncode == 0, "the Python example exits 0 (%s)" % r.stderr.strip()[-300:])
        check(re.search(r"^plan: PLAN_STATUS_OPTIMAL, DXT 0\.68811", r.stdout, re.M) is not None,
              "plan: OPTIMAL with the paper scenario's DXT 0.68811")
        check(re.search(r"^evaluate: DXT 0\.68811\d*, within limits True", r.stdout, re.M) is not None,
              "evaluate: the same DXT, within limits")
        m = re.search(r"^stream: 40 frames sent, (\d+) answered", r.stdout, re.M)
        check(m is not None and int(m.group(1)) == 40, "stream: 40 frames answered")
        check(server.poll() is None, "graspd still runs")
    finally:
        server.terminate()
        server.wait(timeout=30)
elif mode == "cpp":
    build_dir, source_dir, work = sys.argv[2:5]
    shutil.rmtree(work, ignore_errors=True)
    prefix = os.path.join(work, "prefix")
    r = run(["cmake", "--install", build_dir, "--prefix", prefix], timeout=300)
    check(r.returncode == 0, "cmake --install")
    for path in ["bin/graspd", "bin/graspctl", "bin/graspbench", "include/grasp/planner.h",
                 "include/graspplan/grasp_client.h", "include/graspplan/v1/grasp_planner.grpc.pb.h",
                 "include/graspplan/status_code_name.h", "include/graspplan/grpc/health/v1/health.grpc.pb.h",
                 "lib/libgrasp_core.a", "lib/libgrasp_client.a",
                 "lib/libgrasp_proto.a", "share/graspplan/proto/graspplan/v1/grasp_planner.proto",
                 "lib/cmake/graspplan/graspplanConfig.cmake", "lib/cmake/graspplan/graspplanConfigVersion.cmake",
                 "lib/cmake/graspplan/graspplanTargets.cmake"]:
        check(os.path.exists(os.path.join(prefix, path)), "installed " + path)
    # Every installed header under include/graspplan or include/grasp: none at the top of include/
    # (where /usr/local/include's other packages are) and none inside gRPC's own include/grpc.
    top = sorted(os.listdir(os.path.join(prefix, "include")))
    check(top == ["grasp", "graspplan"], "include/ holds only grasp/ and graspplan/ (%s)" % top)
    example_build = os.path.join(work, "example")
    r = run(["cmake", "-S", os.path.join(source_dir, "client/examples/cpp"), "-B", example_build,
             "-DCMAKE_BUILD_TYPE=Release", "-DCMAKE_PREFIX_PATH=" + prefix], timeout=300)
    check(r.returncode == 0, "the C++ example configures with find_package(graspplan)")
    r = run(["cmake", "--build", example_build, "-j", "2"], timeout=900)
    check(r.returncode == 0, "the C++ example builds against the installed graspplan")
    server, address = start_graspd(os.path.join(prefix, "bin/graspd"), work)
    try:
        r = run([os.path.join(example_build, "plan_and_check"), address], timeout=120)
        print(r.stdout)
        check(r.returncode == 0, "plan_and_check exits 0")
        check("plan: PLAN_STATUS_OPTIMAL" in r.stdout, "plan: OPTIMAL")
        check(re.search(r"check: fingertips within \S+ m of their contacts", r.stdout) is not None,
              "check: the answer's fingertips by the core library")
    finally:
        server.terminate()
        server.wait(timeout=30)
else:
    sys.exit("unknown mode " + mode)

print("%d failure(s)" % len(failures))
sys.exit(1 if failures else 0)
