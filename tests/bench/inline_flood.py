#!/usr/bin/python3
"""One caller's paper plans while six others flood graspd with distinct ~1 MiB inline hands.

For each graspd given (builds side by side, taking turns round by round), starts it on loopback
with --auth-tokens (seven tokens: each caller is its own caller to graspd's fair admission; on
loopback every connection comes from one host), then for each round measures the latency of
PLANS paper plans sent one at a time by caller 0, first alone and then while callers 1-6 each
send inline hands (the tri3 URDF padded with a 0.96 MB comment, under --max-urdf-bytes, a new hand id each call) in a loop,
each with IN_FLIGHT calls outstanding at a time (a caller that keeps the queue full).
Prints, per build, the median and range over rounds of the p50 and p90 latency, of the p50 of the
time graspd kept the call in its solve queue (the answer's stats.queue_time), and the calls
refused.

usage: inline_flood.py STUBS_DIR REQUEST_JSON TRI3_URDF GRASPD [GRASPD ...] [--rounds N] [--plans N]
                      [--in-flight N] [--flood-starts N]   (defaults 5, 60, 4, the request's)
--flood-starts makes each flooding call a longer solve (options.num_starts), so that the flood
holds graspd's solve slots and fills its queue rather than its network.
"""
import multiprocessing
import os
import random
import statistics
import subprocess
import sys
import tempfile
import threading
import time

args = sys.argv[1:]
settings = {"--rounds": 5, "--plans": 60, "--in-flight": 4, "--flood-starts": 0}
for flag in settings:
    if flag in args:
        i = args.index(flag)
        settings[flag] = int(args[i + 1])
        del args[i:i + 2]
rounds, plans, in_flight = settings["--rounds"], settings["--plans"], settings["--in-flight"]
flood_starts = settings["--flood-starts"]
stubs, request_file, tri3_urdf_file, *builds = args
sys.path.insert(0, stubs)

import grpc  # noqa: E402
from google.protobuf import json_format  # noqa: E402
from graspplan.v1 import grasp_planner_pb2 as pb  # noqa: E402
from graspplan.v1 import grasp_planner_pb2_grpc as pb_grpc  # noqa: E402

paper = json_format.Parse(open(request_file).read(), pb.PlanGraspRequest())
tri3_urdf = open(tri3_urdf_file).read()
tokens = ["flood-bench-token-%d" % k for k in range(7)]


def inline_request(k, n):
    pad = "<!-- %s -->" % ("".join(random.choice("abcdefgh") for _ in range(64)) * 15000)
    d = pb.HandDescription(id="big-%d-%d" % (k, n), palm_link="palm",
                           urdf=tri3_urdf.replace('<robot name="tri3">', '<robot name="tri3">' + pad, 1))
    for name, tip in zip(("thumb", "index", "middle"), ("thumb_tip", "index_tip", "middle_tip")):
        d.fingers.add(name=name, tip_link=tip)
    request = pb.PlanGraspRequest()
    request.CopyFrom(paper)
    request.hand.CopyFrom(pb.HandSource(description=d))
    if flood_starts:
        request.options.num_starts = flood_starts
    return request


def start(graspd, workdir):
    open(os.path.join(workdir, "tokens"), "w").write("\n".join(tokens) + "\n")
    port_file = os.path.join(workdir, "port")
    if os.path.exists(port_file):
        os.remove(port_file)
    server = subprocess.Popen([graspd, "--listen", "127.0.0.1:0", "--port-file", port_file, "--log-level", "warn",
                               "--auth-tokens", os.path.join(workdir, "tokens")],
                              stderr=open(os.path.join(workdir, "log"), "w"))
    end = time.monotonic() + 60
    while not (os.path.exists(port_file) and open(port_file).read().strip()):
        if server.poll() is not None or time.monotonic() > end:
            sys.exit("inline_flood: %s did not start:\n%s" % (graspd, open(os.path.join(workdir, "log")).read()))
        time.sleep(0.05)
    return server, "127.0.0.1:" + open(port_file).read().strip()


def flooder(address, k, stop, sent):
    """Caller k (its own process, so the measuring caller does not share a GIL with it): IN_FLIGHT
    threads, each sending a new inline hand as soon as its last is answered."""
    def loop(j):
        with grpc.insecure_channel(address, options=[("grpc.max_send_message_length", 8 << 20)]) as ch:
            stub = pb_grpc.GraspPlannerServiceStub(ch)
            n = 1000000 * j
            while not stop.is_set():
                n += 1
                try:
                    stub.PlanGrasp(inline_request(k, n), timeout=60, metadata=[("authorization", "Bearer " + tokens[k])])
                    with sent.get_lock():
                        sent.value += 1
                except grpc.RpcError as e:
                    if e.code() != grpc.StatusCode.RESOURCE_EXHAUSTED:  # the flood must be what it says
                        print("inline_flood: a flooding call answered %s %s" % (e.code(), e.details()), file=sys.stderr)
                        os._exit(1)

    threads = [threading.Thread(target=loop, args=(j,)) for j in range(in_flight)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()


def latencies(address, flood):
    stop = multiprocessing.Event()
    sent = multiprocessing.Value("l", 0)
    refused = 0
    floods = [multiprocessing.Process(target=flooder, args=(address, k, stop, sent)) for k in range(1, 7)] if flood else []
    for f in floods:
        f.start()
    try:
        with grpc.insecure_channel(address) as ch:
            stub = pb_grpc.GraspPlannerServiceStub(ch)
            auth = [("authorization", "Bearer " + tokens[0])]
            stub.PlanGrasp(paper, timeout=60, metadata=auth)  # the channel connected, the hand loaded
            if flood:  # the flood under way: every flooding call has been answered once
                end = time.monotonic() + 120
                while sent.value < 6 * in_flight and time.monotonic() < end:
                    time.sleep(0.05)
            seconds, queued, solved = [], [], []
            for _ in range(plans):
                t0 = time.perf_counter()
                try:
                    answer = stub.PlanGrasp(paper, timeout=60, metadata=auth)
                except grpc.RpcError:  # refused (RESOURCE_EXHAUSTED: the queue full)
                    refused += 1
                    seconds.append(float("inf"))
                    continue
                seconds.append(time.perf_counter() - t0)
                queued.append(answer.stats.queue_time.ToTimedelta().total_seconds())
                solved.append(answer.stats.solve_time.ToTimedelta().total_seconds())
                if answer.status != pb.PLAN_STATUS_OPTIMAL:
                    sys.exit("inline_flood: the paper plan answered %s" % pb.PlanStatus.Name(answer.status))
    finally:
        stop.set()
        for f in floods:
            f.join()
    seconds.sort()
    queued.sort()
    solved.sort()
    return (seconds[len(seconds) // 2], seconds[int(len(seconds) * 0.9)], sent.value, refused,
            queued[len(queued) // 2] if queued else float("inf"), solved[len(solved) // 2] if solved else float("inf"))


results = {(b, f): [] for b in builds for f in (False, True)}
print("%d build(s), %d rounds x %d paper plans, 6 flooding callers x %d in flight; %d cores" % (
    len(builds), rounds, plans, in_flight, os.cpu_count()))
for r in range(rounds):
    for b in builds:
        with tempfile.TemporaryDirectory(prefix="inline-flood-") as workdir:
            server, address = start(b, workdir)
            try:
                for flood in (False, True):
                    results[(b, flood)].append(latencies(address, flood))
            finally:
                server.terminate()
                server.wait(timeout=60)


def ms(values):  # a refused plan counts as infinitely late
    return "%.1f ms (%.1f-%.1f)" % (1e3 * statistics.median(values), 1e3 * min(values), 1e3 * max(values))


for b in builds:
    for flood in (False, True):
        rows = results[(b, flood)]
        print("%-28s %-7s p50 %s  p90 %s  queue p50 %s  solve p50 %s  refused %d; inline hands planned %d" % (
            b[-28:], "flooded" if flood else "alone", ms([x[0] for x in rows]), ms([x[1] for x in rows]),
            ms([x[4] for x in rows]), ms([x[5] for x in rows]), sum(x[3] for x in rows), sum(x[2] for x in rows)))
