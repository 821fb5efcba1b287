#!/usr/bin/python3
"""The Python client package (client/python, import name graspplan_client) installed by pip, offline,
and used against a real graspd.

Outside (/usr/bin/python3): a fresh venv with --system-site-packages (Debian's grpcio and
protobuf), `pip install --no-index client/python` with pip's configuration and PIP_* variables set
aside (no index, no find-links: nothing downloaded); without protoc or grpc_python_plugin the build
fails naming the Debian package and installs nothing; the wheel holds only graspplan_client/ and
its .dist-info, and its RECORD verifies (python3-wheel); the backend's sdist builds the same wheel
from a copy elsewhere; client/python is left as it was (no build/, egg-info or bytecode).
Inside (the venv's python, this file again): `import grpc` is still grpcio's; the package's
version is the project's; against graspd on loopback: health, ListHands, the paper case planned
and evaluated, a plan from contacts alone, JSON both ways, streams in lock step (a bad frame
answered with its error) and free-running (the newest wins), INVALID_ARGUMENT naming the field and
DEADLINE_EXCEEDED as graspplan_client.Error; a second graspd with TLS and --auth-tokens reached with
root_certificates and token (UNAUTHENTICATED without it); both graspd exit 0 on SIGTERM.

usage: python_package_test.py GRASPD SOURCE_DIR REQUEST_JSON
"""
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import zipfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import bh3_reference  # noqa: E402

failures = []
passes = []


def check(condition, what):
    print(("ok   " if condition else "FAIL ") + what, flush=True)
    (passes if condition else failures).append(what)
    return condition


def finish():
    print("%d passed, %d failed" % (len(passes), len(failures)))
    sys.exit(1 if failures else 0)


def project_version(source_dir):
    text = open(os.path.join(source_dir, "CMakeLists.txt")).read()
    return re.search(r"project\(graspplan VERSION (\S+)", text).group(1)


def outside(graspd, source_dir, request_file):
    package_dir = os.path.join(source_dir, "client", "python")
    version = project_version(source_dir)
    work = tempfile.mkdtemp(prefix="graspplan-pkg-")

    def tree():
        found = set()
        for dirpath, _, filenames in os.walk(package_dir):
            for f in filenames:
                path = os.path.join(dirpath, f)
                found.add((os.path.relpath(path, package_dir), os.path.getmtime(path)))
        return found

    before = tree()
    venv = os.path.join(work, "venv")
    r = subprocess.run(["/usr/bin/python3", "-m", "venv", "--system-site-packages", venv], capture_output=True,
                       text=True, timeout=300)
    if not check(r.returncode == 0, "venv --system-site-packages" + (
            "" if r.returncode == 0 else " (%s)" % r.stderr.strip()[-300:])):
        finish()
    python = os.path.join(venv, "bin", "python")
    # No index, no find-links, no configuration file: only what is on this machine.
    env = {k: v for k, v in os.environ.items() if not k.startswith("PIP_")}
    env["PIP_CONFIG_FILE"] = os.devnull

    def pip(*args, **extra):
        r = subprocess.run([python, "-m", "pip"] + list(args) + ["--no-index", "--no-cache-dir"],
                           capture_output=True, text=True, timeout=300, env=dict(env, **extra))
        return r.returncode, r.stdout + r.stderr

    for var, value, package in [("PROTOC", "/nonexistent/protoc", "protobuf-compiler"),
                                ("GRPC_PYTHON_PLUGIN", "/nonexistent/grpc_python_plugin", "protobuf-compiler-grpc")]:
        code, out = pip("install", package_dir, **{var: value})
        said = [line.strip() for line in out.splitlines() if "BuildError: graspplan-client:" in line]
        check(code != 0 and any(("install Debian's %s, or set %s" % (package, var)) in line for line in said),
              "%s=%s: the build fails naming %s (%s)" % (var, value, package, said or out.strip()[-300:]))
    code, out = pip("show", "graspplan-client")
    check(code != 0, "nothing installed by the failed builds")

    code, out = pip("install", package_dir)
    print(out)
    check(code == 0 and ("Successfully installed graspplan-client-" + version) in out,
          "pip install --no-index client/python: graspplan-client %s" % version)
    check("Requirement already satisfied: grpcio" in out and "Requirement already satisfied: protobuf" in out,
          "grpcio and protobuf: Debian's (already satisfied)")

    wheels, from_sdist = os.path.join(work, "wheels"), os.path.join(work, "from-sdist")
    code, out = pip("wheel", "--no-deps", "-w", wheels, package_dir)
    names = sorted(os.listdir(wheels)) if os.path.isdir(wheels) else []
    check(code == 0 and names == ["graspplan_client-%s-py3-none-any.whl" % version], "pip wheel: %s" % names)
    if names:
        wheel = os.path.join(wheels, names[0])
        entries = zipfile.ZipFile(wheel).namelist()
        info = "graspplan_client-%s.dist-info/" % version
        check(all(n.startswith("graspplan_client/") or n.startswith(info) for n in entries),
              "the wheel holds graspplan_client/ and its .dist-info only (no top-level graspplan or grpc)")
        for n in ["graspplan_client/_proto/grasp_planner_pb2.py", "graspplan_client/_proto/grasp_planner_pb2_grpc.py",
                  "graspplan_client/_proto/health_pb2.py", "graspplan_client/_proto/health_pb2_grpc.py",
                  "graspplan_client/py.typed", info + "METADATA", info + "WHEEL", info + "RECORD"]:
            check(n in entries, "the wheel has " + n)
        # python3-wheel checks every file against its RECORD line (sha256 and size) as it unpacks.
        r = subprocess.run(["/usr/bin/python3", "-m", "wheel", "unpack", "-d", os.path.join(work, "unpacked"), wheel],
                           capture_output=True, text=True, timeout=60)
        check(r.returncode == 0, "python3 -m wheel unpack: the RECORD verifies (%s)" % r.stderr.strip()[-300:])
        # The sdist (its own .proto files and version) builds the same wheel from a copy elsewhere.
        r = subprocess.run(["/usr/bin/python3", "-B", "-c", "import sys; sys.path.insert(0, sys.argv[1]); "
                            "import build_backend; print(build_backend.build_sdist(sys.argv[2]))", package_dir, work],
                           capture_output=True, text=True, timeout=60)
        sdist = os.path.join(work, r.stdout.strip())
        check(r.returncode == 0 and sdist.endswith("graspplan_client-%s.tar.gz" % version),
              "build_sdist: %s %s" % (r.stdout.strip(), r.stderr.strip()[-300:]))
        code, out = pip("wheel", "--no-deps", "-w", from_sdist, sdist)
        other = os.path.join(from_sdist, names[0])
        record = lambda w: zipfile.ZipFile(w).read(info + "RECORD")  # noqa: E731
        check(code == 0 and os.path.exists(other) and record(other) == record(wheel),
              "the sdist's wheel (built from its copy in pip's temporary folder): the same files, byte for byte" +
              ("" if code == 0 else " (%s)" % out.strip()[-300:]))

    after = tree()
    check(after == before, "client/python as it was (new or changed: %s)" % sorted(after - before))

    print("--- in the venv ---", flush=True)
    r = subprocess.run([python, os.path.abspath(__file__), "--inside", graspd, request_file, version, work],
                       timeout=600, cwd=work)
    check(r.returncode == 0, "the checks in the venv pass (exit %d)" % r.returncode)
    shutil.rmtree(work, ignore_errors=True)
    finish()


def start_graspd(graspd, workdir, name, extra=()):
    port_file = os.path.join(workdir, name + ".port")
    log = open(os.path.join(workdir, name + ".stderr"), "w")
    server = subprocess.Popen([graspd, "--listen", "127.0.0.1:0", "--port-file", port_file] + list(extra), stderr=log)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and server.poll() is None:
        text = open(port_file).read().strip() if os.path.exists(port_file) else ""
        if text.isdigit():
            return server, "127.0.0.1:" + text
        time.sleep(0.01)
    server.kill()
    sys.exit("graspd %s did not start: %s" % (name, open(log.name).read()[-2000:]))


def stop_graspd(server, name):
    server.send_signal(signal.SIGTERM)
    try:
        code = server.wait(timeout=30)
    except subprocess.TimeoutExpired:
        server.kill()
        code = None
    check(code == 0, "graspd %s exits 0 on SIGTERM (%r)" % (name, code))


def inside(graspd, request_file, version, work):
    import pickle
    import socket

    import grpc
    import graspplan_client as gc
    from graspplan_client import pb

    package = os.path.dirname(gc.__file__)
    check(package.startswith(sys.prefix), "graspplan_client from the venv (%s)" % package)
    check(not os.path.abspath(grpc.__file__).startswith(package) and hasattr(grpc, "insecure_channel"),
          "import grpc is grpcio's (%s)" % grpc.__file__)
    check(gc.__version__ == version, "graspplan_client.__version__ %s (CMakeLists.txt: %s)" % (gc.__version__, version))
    check(pb.PlanGraspResponse.__module__ == "graspplan_client._proto.grasp_planner_pb2",
          "the messages' module is where they are installed (%s)" % pb.PlanGraspResponse.__module__)
    check(pickle.loads(pickle.dumps(gc.paper_request())) == gc.paper_request(), "a message pickles and back")
    check(gc.paper_request() == gc.from_json(open(request_file).read(), pb.PlanGraspRequest),
          "paper_request() is tests/data/paper_sphere.request.json")

    server, address = start_graspd(graspd, work, "plain")
    try:
        with gc.Client(address) as client:
            check(client.health() == "SERVING", "health SERVING")
            hands = {h.id: h for h in client.list_hands()}
            check("bh3" in hands and [f.name for f in hands["bh3"].fingers] == ["thumb", "index", "middle"],
                  "ListHands: bh3 with thumb, index, middle (%s)" % sorted(hands))

            answer = client.plan(gc.paper_request())
            check(answer.status == pb.PLAN_STATUS_OPTIMAL, "paper case OPTIMAL (%s)" % answer.message)
            check(answer.hand_id == "bh3" and len(answer.joints) == len(hands["bh3"].joints) == 9,
                  "bh3's 9 joints (%d)" % len(answer.joints))
            check(abs(answer.dexterity - 0.688114) < 1e-6, "the paper case's DXT 0.688114 (%r)" % answer.dexterity)
            check([f.name for f in answer.fingers] == ["thumb", "middle", "index"] and
                  all(f.reached and f.residual <= 1e-6 for f in answer.fingers), "every fingertip on its contact")
            check(all(j.lower <= j.position <= j.upper for j in answer.joints), "every joint within limits")
            problems = bh3_reference.check_answer(gc.paper_request(), answer)
            check(not problems, "by the independent bh3 reference (bh3_reference.py): contacts, limits, DXT %s" % problems)
            check(gc.from_json(gc.to_json(answer), pb.PlanGraspResponse) == answer and
                  '"palm_pose"' in gc.to_json(answer) and '"skipped_frames": 0' in gc.to_json(answer),
                  "to_json / from_json: graspctl's field names, defaults printed, read back equal")

            evaluated = client.evaluate(gc.evaluate_request(answer))
            check(evaluated.dexterity == answer.dexterity and evaluated.within_limits,
                  "evaluate gives back the plan's DXT, within limits (%r)" % evaluated.dexterity)

            contacts = {c.finger: (c.position.x, c.position.y, c.position.z) for c in gc.paper_request().contacts}
            alone = client.plan(gc.plan_request("bh3", contacts))
            check(alone.status == pb.PLAN_STATUS_OPTIMAL and len(alone.fingers) == 3 and
                  all(f.reached and f.residual <= 1e-6 for f in alone.fingers),
                  "plan_request: contacts alone (no human hand) OPTIMAL, on the contacts (%s)" % alone.message)

            def frames(n, bad=None):
                """The paper case moved 0.5 mm along x per frame; frame `bad` names a finger bh3 lacks."""
                for i in range(n):
                    frame = gc.paper_request()
                    for c in frame.contacts:
                        c.position.x += 0.0005 * i
                    frame.human.palm_pose.position.x += 0.0005 * i
                    if i == bad:
                        frame.contacts[0].finger = "ring"
                    yield frame

            answers = list(client.stream(frames(6, bad=3), lock_step=True, timeout=120))
            check([a.frame for a in answers] == list(range(6)) and all(a.skipped_frames == 0 for a in answers),
                  "lock step: 6 frames, 6 answers in order, none skipped (%s)" % [a.frame for a in answers])
            good = [a for i, a in enumerate(answers) if i != 3]
            check(all(a.status == pb.PLAN_STATUS_OPTIMAL and not a.HasField("error") for a in good),
                  "lock step: the good frames OPTIMAL")
            check(len(answers) == 6 and answers[3].error.code == grpc.StatusCode.INVALID_ARGUMENT.value[0] and
                  answers[3].error.message.startswith("contacts[0].finger: unknown finger 'ring'"),
                  "lock step: the bad frame answered with INVALID_ARGUMENT naming the field, the stream goes on")
            answers = list(client.stream(frames(20), timeout=120))
            # A stream paced by its sender gives each frame half the frames' arrival interval (2-50 ms;
            # server/README): a solve a newer frame overtakes stops there, and so may the last one in a
            # slow (sanitizer) build, so each answer is a plan (OPTIMAL, FEASIBLE or INCOMPLETE), the
            # newest frame answered.
            check(answers and answers[-1].frame == 19 and sum(1 + a.skipped_frames for a in answers) == 20 and
                  all(a.status in (pb.PLAN_STATUS_OPTIMAL, pb.PLAN_STATUS_FEASIBLE, pb.PLAN_STATUS_INCOMPLETE) for a in answers),
                  "free-running: the newest answered with a plan, answered + skipped = 20 (%s)" %
                  [(a.frame, a.skipped_frames, pb.PlanStatus.Name(a.status)) for a in answers])

            for request, field in [(pb.PlanGraspRequest(), "hand: missing"),
                                   (gc.plan_request("bh3", {"ring": (0.0, 0.0, 0.04)}), "contacts[0].finger: unknown")]:
                try:
                    client.plan(request)
                    check(False, "a bad request raises graspplan_client.Error")
                except gc.Error as e:
                    check(e.code == grpc.StatusCode.INVALID_ARGUMENT and e.details.startswith(field) and
                          isinstance(e.__cause__, grpc.RpcError) and str(e).startswith("INVALID_ARGUMENT: " + field),
                          "Error INVALID_ARGUMENT naming the field: %s" % e)
            # A deadline passed: against a port that listens and never answers, so that no answer can
            # beat the client's timer (graspd answers a deadline spent in its queue within microseconds,
            # which on a loaded machine came back before a 0.1 ms timer fired).
            silent = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            silent.bind(("127.0.0.1", 0))
            silent.listen(1)
            try:
                with gc.Client("127.0.0.1:%d" % silent.getsockname()[1]) as mute:
                    mute.plan(gc.paper_request(), timeout=0.2)
                check(False, "a deadline passed raises Error")
            except gc.Error as e:
                check(e.code == grpc.StatusCode.DEADLINE_EXCEEDED, "a deadline passed: Error DEADLINE_EXCEEDED (%s)" % e)
            finally:
                silent.close()
        try:
            client.health()
            check(False, "the channel is closed after the with block")
        except ValueError as e:
            check("closed" in str(e), "the channel is closed after the with block (%s)" % e)
    finally:
        stop_graspd(server, "plain")

    # TLS and a bearer token: certificates made here with openssl (server certificate for 127.0.0.1).
    pki = os.path.join(work, "pki")
    os.makedirs(pki)
    script = ("set -e\n"
              "openssl req -x509 -newkey rsa:2048 -nodes -keyout ca.key -out ca.pem -days 2 -subj /CN=test-ca\n"
              "printf 'subjectAltName=IP:127.0.0.1,DNS:localhost\\n' > san.ext\n"
              "openssl req -newkey rsa:2048 -nodes -keyout server.key -out server.csr -subj /CN=localhost\n"
              "openssl x509 -req -in server.csr -CA ca.pem -CAkey ca.key -CAcreateserial -out server.pem -days 2 "
              "-extfile san.ext\n"
              "printf 'secret-token\\n' > tokens.txt\n")
    r = subprocess.run(["/bin/sh", "-c", script], cwd=pki, capture_output=True, text=True, timeout=120)
    if not check(r.returncode == 0, "openssl: a CA and a server certificate" + (
            "" if r.returncode == 0 else " (%s)" % r.stderr.strip()[-300:])):
        return
    p = lambda f: os.path.join(pki, f)  # noqa: E731
    server, address = start_graspd(graspd, work, "tls", ["--tls-cert", p("server.pem"), "--tls-key", p("server.key"),
                                                         "--auth-tokens", p("tokens.txt")])
    try:
        ca = open(p("ca.pem"), "rb").read()
        with gc.Client(address, root_certificates=ca, token="secret-token") as client:
            answer = client.plan(gc.paper_request())
            check(answer.status == pb.PLAN_STATUS_OPTIMAL, "TLS + token: the paper case OPTIMAL")
        with gc.Client(address, root_certificates=ca) as client:
            check(client.health() == "SERVING", "TLS, no token: health SERVING (probes need none)")
            try:
                client.plan(gc.paper_request())
                check(False, "TLS, no token: the plan refused")
            except gc.Error as e:
                check(e.code == grpc.StatusCode.UNAUTHENTICATED, "TLS, no token: Error UNAUTHENTICATED (%s)" % e)
    finally:
        stop_graspd(server, "tls")


if __name__ == "__main__":
    if sys.argv[1] == "--inside":
        inside(*sys.argv[2:6])
        finish()
    outside(*sys.argv[1:4])
