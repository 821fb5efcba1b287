#!/usr/bin/python3
"""graspd against hostile clients: raw HTTP/2 frames and raw gRPC messages written here (hyperframe +
hpack, Debian's python3-h2 family; no gRPC library on the attacking side), and grpcio for the checks.

Each probe attacks a real graspd on loopback; after it, graspd must be alive, must answer the paper
scenario with the same DXT as before the suite, and its RSS, threads and open descriptors must come
back within the bounds below. graspd's peak RSS over the whole suite (VmHWM) must stay under the
ceiling graspd's README states. Nothing here asserts a duration: the waits are bounds on how long a
probe may take, and a probe is judged by what graspd answered and what it holds afterwards.

usage: hostile_test.py GRASPD STUBS_DIR PAPER_REQUEST_JSON TRI3_URDF [PROBE_NAME_SUBSTRING]
"""
import faulthandler
import gzip
import json
import os
import random
import re
import signal
import socket
import ssl
import struct
import subprocess
import sys
import tempfile
import threading
import time

import hpack
from hyperframe.frame import (ContinuationFrame, DataFrame, Frame, GoAwayFrame, HeadersFrame, PingFrame,
                              RstStreamFrame, SettingsFrame, WindowUpdateFrame)

graspd, stubs, request_file, tri3_urdf_file = sys.argv[1:5]
only = sys.argv[5] if len(sys.argv) > 5 else ""
sys.path.insert(0, stubs)

import grpc  # noqa: E402
from google.protobuf import json_format  # noqa: E402
from graspplan.v1 import grasp_planner_pb2 as pb  # noqa: E402
from graspplan.v1 import grasp_planner_pb2_grpc as pb_grpc  # noqa: E402

MiB = 1 << 20
# graspd's stated memory ceiling (README.md, "Reliability"): peak RSS under any client.
RSS_CEILING = 256 * MiB
# After a probe, once graspd is idle again: RSS within this of where the suite started, and threads
# and descriptors within these of their idle counts.
RSS_SETTLE = 48 * MiB
THREADS_SETTLE = 16
FDS_SETTLE = 16

# A sanitizer build's RSS is its shadow memory and quarantine: memory bounds are not checked there
# (everything else is, and any sanitizer report in graspd's log fails the suite).
NO_MEMORY_CHECKS = os.environ.get("GRASP_HOSTILE_NO_MEMORY_CHECKS") == "1"
SANITIZER_REPORTS = [b"ERROR: AddressSanitizer", b"ERROR: LeakSanitizer", b"runtime error:",
                     b"WARNING: ThreadSanitizer"]

failures = []
passes = []


def check(condition, what):
    print(("ok   " if condition else "FAIL ") + what, flush=True)
    (passes if condition else failures).append(what)
    return condition


# --- graspd -----------------------------------------------------------------------------------

class Graspd:
    def __init__(self, *args):
        self.dir = tempfile.mkdtemp(prefix="graspd-hostile-")
        port_file = os.path.join(self.dir, "port")
        self.log_path = os.path.join(self.dir, "stderr")
        self.log = open(self.log_path, "wb")
        self.proc = subprocess.Popen([graspd, "--listen", os.environ.get("HOSTILE_LISTEN", "127.0.0.1:0"), "--port-file", port_file] + list(args),
                                     stderr=self.log)
        deadline = time.monotonic() + 30
        while not os.path.exists(port_file) and time.monotonic() < deadline and self.proc.poll() is None:
            time.sleep(0.01)
        self.port = int(open(port_file).read())
        self.address = "127.0.0.1:%d" % self.port

    def status(self):
        fields = {}
        for line in open("/proc/%d/status" % self.proc.pid):
            key, _, value = line.partition(":")
            fields[key] = value.strip()
        return {"rss": int(fields["VmRSS"].split()[0]) * 1024, "hwm": int(fields["VmHWM"].split()[0]) * 1024,
                "threads": int(fields["Threads"]), "fds": len(os.listdir("/proc/%d/fd" % self.proc.pid))}

    def alive(self):
        return self.proc.poll() is None

    def log_bytes(self):
        self.log.flush()
        return open(self.log_path, "rb").read()

    def stop(self):
        code = self._stop()
        log = self.log_bytes()
        for report in SANITIZER_REPORTS:
            check(report not in log, "graspd's log has no '%s'" % report.decode())
        return code

    def _stop(self):
        if self.alive():
            self.proc.send_signal(signal.SIGTERM)
            try:
                return self.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                return None
        return self.proc.returncode


# --- a raw HTTP/2 client ------------------------------------------------------------------------

PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n"


def grpc_message(body, compressed=False, length=None):
    return struct.pack(">BI", 1 if compressed else 0, len(body) if length is None else length) + body


class RawH2:
    """HTTP/2 by hand: frames are written as given (no client-side limit on streams, headers or
    flow control unless a probe keeps to it), and read back one at a time."""

    def __init__(self, port, tls=False, timeout=10.0):
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=timeout)
        if tls:
            context = ssl.SSLContext(ssl.PROTOCOL_TLS_CLIENT)
            context.check_hostname = False
            context.verify_mode = ssl.CERT_NONE
            context.set_alpn_protocols(["h2"])
            self.sock = context.wrap_socket(self.sock, server_hostname="localhost")
        self.encoder = hpack.Encoder()
        self.decoder = hpack.Decoder()
        self.decoder.max_header_list_size = 1 << 24
        self.decoder.max_allowed_table_size = 1 << 16
        self.buffer = b""
        self.next_stream = 1
        self.window = 65535  # the connection's send window
        self.stream_windows = {}
        self.initial_window = 65535
        self.closed = False
        self.goaway = None
        self.sock.sendall(PREFACE + SettingsFrame(0, settings={SettingsFrame.INITIAL_WINDOW_SIZE: 1 << 24})
                          .serialize() + WindowUpdateFrame(0, window_increment=1 << 28).serialize())

    def send(self, *frames):
        self.sock.sendall(b"".join(f.serialize() for f in frames))

    def headers_frame(self, path, extra=(), end_stream=False, stream_id=None, raw_block=None):
        if stream_id is None:
            stream_id = self.next_stream
            self.next_stream += 2
        block = raw_block if raw_block is not None else self.encoder.encode(
            [(b":method", b"POST"), (b":scheme", b"http"), (b":path", path.encode()), (b":authority", b"localhost"),
             (b"content-type", b"application/grpc"), (b"te", b"trailers")] + list(extra))
        frame = HeadersFrame(stream_id, data=block)
        frame.flags.add("END_HEADERS")
        if end_stream:
            frame.flags.add("END_STREAM")
        self.stream_windows[stream_id] = self.initial_window
        return stream_id, frame

    def open_stream(self, path, extra=(), end_stream=False):
        stream_id, frame = self.headers_frame(path, extra, end_stream)
        self.send(frame)
        return stream_id

    def data(self, stream_id, payload, end_stream=True):
        frames = []
        for at in range(0, max(len(payload), 1), 16384):
            f = DataFrame(stream_id, data=payload[at:at + 16384])
            frames.append(f)
        if end_stream:
            frames[-1].flags.add("END_STREAM")
        self.send(*frames)

    def read_frame(self, timeout):
        self.sock.settimeout(timeout)
        while len(self.buffer) < 9:
            chunk = self.sock.recv(1 << 16)
            if not chunk:
                self.closed = True
                return None
            self.buffer += chunk
        frame, length = Frame.parse_frame_header(memoryview(self.buffer[:9]))
        while len(self.buffer) < 9 + length:
            chunk = self.sock.recv(1 << 16)
            if not chunk:
                self.closed = True
                return None
            self.buffer += chunk
        frame.parse_body(memoryview(self.buffer[9:9 + length]))
        self.buffer = self.buffer[9 + length:]
        if isinstance(frame, SettingsFrame) and "ACK" not in frame.flags:
            if SettingsFrame.INITIAL_WINDOW_SIZE in frame.settings:
                self.initial_window = frame.settings[SettingsFrame.INITIAL_WINDOW_SIZE]
            ack = SettingsFrame(0)
            ack.flags.add("ACK")
            self.send(ack)
        elif isinstance(frame, PingFrame) and "ACK" not in frame.flags:
            pong = PingFrame(0, opaque_data=frame.opaque_data)
            pong.flags.add("ACK")
            self.send(pong)
        elif isinstance(frame, WindowUpdateFrame):
            if frame.stream_id == 0:
                self.window += frame.window_increment
            else:
                self.stream_windows[frame.stream_id] = self.stream_windows.get(frame.stream_id, 0) + \
                    frame.window_increment
        elif isinstance(frame, DataFrame) and frame.flow_controlled_length:
            # Give the window back at once: the probes never starve graspd of window to write in.
            self.send(WindowUpdateFrame(0, window_increment=frame.flow_controlled_length))
        elif isinstance(frame, GoAwayFrame):
            self.goaway = frame.error_code
        return frame

    def decode(self, frame):
        block = frame.data
        while "END_HEADERS" not in frame.flags:
            frame = self.read_frame(10)
            assert isinstance(frame, ContinuationFrame)
            block += frame.data
        return {k.decode("latin-1") if isinstance(k, bytes) else k: v.decode("latin-1") if isinstance(v, bytes) else v
                for k, v in self.decoder.decode(block, raw=True)}

    def result(self, stream_id, timeout=30.0):
        """Reads until the stream ends: {'headers', 'trailers', 'data', 'status', 'message', 'reset'}."""
        out = {"headers": {}, "trailers": {}, "data": b"", "status": None, "message": None, "reset": None}
        end = time.monotonic() + timeout
        seen_headers = False
        while time.monotonic() < end:
            try:
                frame = self.read_frame(max(0.01, end - time.monotonic()))
            except (socket.timeout, ConnectionError, OSError):
                break
            if frame is None:
                break
            if isinstance(frame, HeadersFrame):
                block = self.decode(frame)
                if frame.stream_id != stream_id:
                    continue
                if seen_headers or "grpc-status" in block:
                    out["trailers"].update(block)
                else:
                    out["headers"].update(block)
                seen_headers = True
                if "END_STREAM" in frame.flags:
                    break
            elif isinstance(frame, DataFrame) and frame.stream_id == stream_id:
                out["data"] += frame.data
                if "END_STREAM" in frame.flags:
                    break
            elif isinstance(frame, RstStreamFrame) and frame.stream_id == stream_id:
                out["reset"] = frame.error_code
                break
            elif isinstance(frame, GoAwayFrame):
                break
        trailers = out["trailers"] if out["trailers"] else out["headers"]
        if "grpc-status" in trailers:
            out["status"] = int(trailers["grpc-status"])
            out["message"] = trailers.get("grpc-message", "")
        return out

    def close(self):
        try:
            self.sock.close()
        except OSError:
            pass


def raw_call(port, path, body=b"", extra=(), tls=False, timeout=30.0):
    """One call on a fresh raw connection: HEADERS with `extra`, the message, the result."""
    h2 = RawH2(port, tls=tls)
    try:
        sid = h2.open_stream(path, list(extra))
        h2.data(sid, grpc_message(body))
        return h2.result(sid, timeout=timeout)
    finally:
        h2.close()


def unpercent(text):
    return re.sub(r"%([0-9A-Fa-f]{2})", lambda m: chr(int(m.group(1), 16)), text or "")


# --- the valid request and the bounds checked after every probe --------------------------------

paper = json_format.Parse(open(request_file).read(), pb.PlanGraspRequest())
tri3_urdf = open(tri3_urdf_file).read()


def tri3_hand(urdf=None, hand_id="tri3-inline", finger_names=("thumb", "index", "middle")):
    d = pb.HandDescription(id=hand_id, urdf=tri3_urdf if urdf is None else urdf, palm_link="palm")
    for name, tip in zip(finger_names, ("thumb_tip", "index_tip", "middle_tip")):
        d.fingers.add(name=name, tip_link=tip)
    return pb.HandSource(description=d)


class Checker:
    def __init__(self, server, baseline_dxt=None):
        self.server = server
        self.channel = grpc.insecure_channel(server.address)
        grpc.channel_ready_future(self.channel).result(timeout=20)
        self.stub = pb_grpc.GraspPlannerServiceStub(self.channel)
        self.dxt = baseline_dxt
        self.peak = 0

    def valid_plan(self, what):
        # A probe may leave graspd busy for a moment (a solve the probe started ending at its cap):
        # RESOURCE_EXHAUSTED is tried again, a bounded number of times.
        for _ in range(100):
            try:
                answer = self.stub.PlanGrasp(paper, timeout=60)
                break
            except grpc.RpcError as e:
                if e.code() != grpc.StatusCode.RESOURCE_EXHAUSTED:
                    return check(False, "%s: the paper plan answered %s %s" % (what, e.code(), e.details()))
                time.sleep(0.1)
        else:
            return check(False, "%s: the paper plan was refused 100 times" % what)
        if self.dxt is None:
            self.dxt = answer.dexterity
        return check(answer.status == pb.PLAN_STATUS_OPTIMAL and answer.dexterity == self.dxt,
                     "%s: the paper plan is OPTIMAL with the same DXT (%r)" % (what, answer.dexterity))

    def reset_peak(self):
        """Starts graspd's peak RSS (VmHWM) afresh, so that each probe's peak is its own."""
        with open("/proc/%d/clear_refs" % self.server.proc.pid, "w") as f:
            f.write("5")

    def settle(self, what, idle):
        """graspd alive, answering the paper scenario, its peak RSS during the probe under
        RSS_CEILING, and back within the bounds of `idle`."""
        if not check(self.server.alive(), "%s: graspd is alive" % what):
            return False
        self.valid_plan(what)
        s = self.server.status()
        end = time.monotonic() + 20  # graspd returns freed memory within its trim period (5 s)
        while time.monotonic() < end and ((s["rss"] > idle["rss"] + RSS_SETTLE and not NO_MEMORY_CHECKS) or
                                          s["threads"] > idle["threads"] + THREADS_SETTLE or
                                          s["fds"] > idle["fds"] + FDS_SETTLE):
            time.sleep(0.25)
            s = self.server.status()
        self.peak = max(self.peak, s["hwm"])
        print("     %s: rss %.1f MiB (idle %.1f), peak so far %.1f MiB, threads %d (%d), fds %d (%d)" % (
            what, s["rss"] / MiB, idle["rss"] / MiB, s["hwm"] / MiB, s["threads"], idle["threads"], s["fds"],
            idle["fds"]), flush=True)
        if NO_MEMORY_CHECKS:
            print("     (sanitizer build: memory figures not checked)")
            check(s["threads"] <= idle["threads"] + THREADS_SETTLE, "%s: threads back near idle" % what)
            check(s["fds"] <= idle["fds"] + FDS_SETTLE, "%s: descriptors back near idle" % what)
            return True
        check(s["hwm"] <= RSS_CEILING, "%s: peak RSS %.1f MiB within the ceiling of %d MiB" % (
            what, s["hwm"] / MiB, RSS_CEILING // MiB))
        check(s["rss"] <= idle["rss"] + RSS_SETTLE, "%s: RSS back within %d MiB of idle" % (what, RSS_SETTLE // MiB))
        check(s["threads"] <= idle["threads"] + THREADS_SETTLE, "%s: threads back near idle" % what)
        check(s["fds"] <= idle["fds"] + FDS_SETTLE, "%s: descriptors back near idle" % what)
        return True


PLAN = "/graspplan.v1.GraspPlannerService/PlanGrasp"
LIST = "/graspplan.v1.GraspPlannerService/ListHands"
EVALUATE = "/graspplan.v1.GraspPlannerService/EvaluateDexterity"
HEALTH = "/grpc.health.v1.Health/Check"
REFLECTION = "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo"
PRINTABLE = re.compile(rb"^[\x20-\x7e]*$")
UNSAFE_LOG = re.compile(rb"[\x00-\x09\x0b-\x1f\x7f-\xff]")  # any byte but printable ASCII and newline


# --- probes -------------------------------------------------------------------------------------

def probe_request_ids(server, checker):
    """x-request-id with control characters, DEL, non-ASCII and over-long values, on every kind of
    RPC: answered, never echoed raw, never written raw to the log."""
    values = [b"ab\x01cd", b"id\rFAKE", b"a\tb", "caf\u00e9".encode(), b"x\x7fy", b"\x00", b"\x1b[31mred",
              b"a" * 4000, b"ok-id_1.2:3", b" lead", b"%00%n%s"]
    for path, body in [(LIST, b""), (PLAN, paper.SerializeToString()), (HEALTH, b""), (EVALUATE, b"")]:
        for value in values:
            r = raw_call(server.port, path, body, extra=[(b"x-request-id", value)])
            echoed = r["headers"].get("x-request-id", r["trailers"].get("x-request-id"))
            answered = r["status"] is not None
            if path == HEALTH:
                ok = answered
            elif value == b"ok-id_1.2:3":
                ok = answered and echoed == value.decode()
            else:
                ok = answered and echoed is not None and PRINTABLE.match(echoed.encode("latin-1")) and \
                    echoed.encode("latin-1") != value and 0 < len(echoed) <= 128
            check(ok and server.alive(), "x-request-id %r on %s: answered (status %s), echoed %r" % (
                value[:24], path.rsplit("/", 1)[1], r["status"], (echoed or "")[:40]))
    log = server.log_bytes()
    check(not UNSAFE_LOG.search(log), "the log holds printable ASCII only (%s)" % UNSAFE_LOG.findall(log)[:5])
    # The connections come through graspd's relay, and the log still names the client.
    peers = set(re.findall(rb" peer=(\S+)", log))
    check("HOSTILE_LISTEN" in os.environ or peers and all(p.startswith(b"ipv4:127.0.0.1:") for p in peers),
          "the log's peers are the clients' addresses (%s)" % sorted(peers)[:3])


def probe_request_ids_tls(tls_server, token):
    """The same header on a TLS + --auth-tokens server, without a token and with one."""
    for value in [b"ab\x01cd", b"id\rFAKE", "caf\u00e9".encode()]:
        for extra in ([], [(b"authorization", ("Bearer " + token).encode())]):
            r = raw_call(tls_server.port, LIST, b"", extra=[(b"x-request-id", value)] + extra, tls=True)
            expected = 0 if extra else 16  # OK, UNAUTHENTICATED
            check(r["status"] == expected and tls_server.alive(), "TLS, %s token, x-request-id %r: status %s" % (
                "a" if extra else "no", value, r["status"]))
    # Reflection is not served under --auth-tokens (gRPC's reflection service cannot check the token).
    list_services = b"\x3a\x00"  # ServerReflectionRequest{list_services: ""}
    r = raw_call(tls_server.port, REFLECTION, list_services, tls=True)
    check(r["status"] == 12 and b"GraspPlanner" not in r["data"],
          "TLS + tokens, reflection without a token: not served, UNIMPLEMENTED (status %s)" % r["status"])
    r = raw_call(tls_server.port, REFLECTION, list_services, tls=True,
                 extra=[(b"authorization", ("Bearer " + token).encode())])
    check(r["status"] == 12, "TLS + tokens, reflection with the token: not served either (status %s)" % r["status"])
    r = raw_call(tls_server.port, HEALTH, b"", tls=True)
    check(r["status"] == 0, "TLS, health without a token: OK (status %s)" % r["status"])


ENTITY_PAYLOADS = [
    # (what, pattern, replacement, count): each decodes to printf conversions once TinyXML reads it.
    ("origin xyz", r'<origin xyz="[^"]*"', '<origin xyz="&#37;s&#37;n 0 0"', 1),
    ("origin xyz hex", r'<origin xyz="[^"]*"', '<origin xyz="&#x25;n 0 0"', 1),
    ("four %p", r'<origin xyz="[^"]*"', '<origin xyz="&#37;p&#37;p&#37;p&#37;p 0 0"', 1),
    ("leading zeros", r'<origin xyz="[^"]*"', '<origin xyz="&#0037;n 0 0"', 1),
    ("upper-case hex", r'<origin xyz="[^"]*"', '<origin xyz="&#X25;n 0 0"', 1),
    ("hex zeros", r'<origin xyz="[^"]*"', '<origin xyz="&#x0025;s 0 0"', 1),
    ("rpy", r'rpy="[^"]*"', 'rpy="&#37;s 0 0"', 1),
    ("joint type", r'type="revolute"', 'type="&#37;n&#37;n"', 1),
    ("limit lower", r'lower="[^"]*"', 'lower="&#37;n&#37;s"', 1),
    ("axis", r'<axis xyz="[^"]*"', '<axis xyz="&#x25;x&#x25;p&#x25;n"', 1),
    ("link name", r'thumb_tip', 'thumb_tip&#37;n', 0),
    ("text content", r'<link name="palm"/>', '<link name="palm">&#37;n&#37;s</link>', 1),
    ("cdata", r'<link name="palm"/>', '<link name="palm"><![CDATA[%n%s]]></link>', 1),
]


def probe_entity_urdf(server, checker):
    """URDF text whose character references decode to printf conversions: refused, no pointer in
    the message, graspd alive."""
    for what, pattern, replacement, count in ENTITY_PAYLOADS:
        urdf = re.sub(pattern, replacement, tri3_urdf, count)
        assert urdf != tri3_urdf, what
        request = pb.PlanGraspRequest()
        request.CopyFrom(paper)
        request.hand.CopyFrom(tri3_hand(urdf, hand_id="entity-" + what.replace(" ", "-")))
        try:
            checker.stub.PlanGrasp(request, timeout=30)
            check(False, "entity URDF (%s): refused" % what)
        except grpc.RpcError as e:
            details = e.details() or ""
            check(e.code() == grpc.StatusCode.INVALID_ARGUMENT and details.startswith("hand.description.urdf") and
                  not re.search(r"0x[0-9a-f]{6,}|\(nil\)", details) and server.alive(),
                  "entity URDF (%s): %s %r" % (what, e.code(), details[:120]))
    # A '%' and a reference inside a comment are harmless (the parser drops comments): accepted.
    request = pb.PlanGraspRequest()
    request.CopyFrom(paper)
    request.hand.CopyFrom(tri3_hand(tri3_urdf.replace("<robot name=\"tri3\">",
                                                      "<robot name=\"tri3\"><!-- 100% &#37;n -->", 1)))
    try:
        answer = checker.stub.PlanGrasp(request, timeout=30)
        check(answer.status != pb.PLAN_STATUS_UNSPECIFIED, "a '%' and a reference in a comment are accepted")
    except grpc.RpcError as e:
        check(False, "a '%%' in a comment: %s %s" % (e.code(), e.details()))


def send_raw_call(port, path, prefix_and_body, extra=(), timeout=20.0, time_limit=15.0):
    """Sends one call's DATA within the flow-control windows graspd grants (as a compliant client
    would), for at most time_limit seconds; returns the result."""
    h2 = RawH2(port)
    sid = h2.open_stream(path, list(extra))
    total = len(prefix_and_body)
    sent = 0
    end = time.monotonic() + time_limit
    result = None
    while sent < total and time.monotonic() < end:
        room = min(h2.window, h2.stream_windows.get(sid, 0), total - sent)
        if room > 0:
            chunk = prefix_and_body[sent:sent + min(room, 1 << 20)]
            try:
                h2.data(sid, chunk, end_stream=sent + len(chunk) == total)
            except (BrokenPipeError, ConnectionError, OSError):
                break
            h2.window -= len(chunk)
            h2.stream_windows[sid] -= len(chunk)
            sent += len(chunk)
            continue
        try:  # no window: read what graspd sends (window updates, or its answer)
            frame = h2.read_frame(0.5)
        except socket.timeout:
            continue
        except (ConnectionError, OSError):
            break
        if frame is None:
            break
        if isinstance(frame, (HeadersFrame, RstStreamFrame, GoAwayFrame)) and frame.stream_id in (sid, 0):
            if isinstance(frame, HeadersFrame):
                block = h2.decode(frame)
                result = {"status": int(block["grpc-status"]) if "grpc-status" in block else None,
                          "message": block.get("grpc-message", ""), "reset": None}
                if result["status"] is not None:
                    break
            else:
                result = {"status": None, "message": "", "reset": getattr(frame, "error_code", None)}
                break
    if result is None:
        try:
            result = h2.result(sid, timeout=timeout)
        except (ConnectionError, OSError):
            result = {"status": None, "message": "", "reset": "connection closed"}
    result["sent"] = sent
    h2.close()
    return result


def probe_compression_bomb(server, checker):
    """A gzip body of ~200 KiB that inflates to 200 MiB (and one to 8 MiB, over the message limit)."""
    for size in (200 * MiB, 8 * MiB):
        body = gzip.compress(b"\0" * size, compresslevel=9)
        r = send_raw_call(server.port, PLAN, grpc_message(body, compressed=True), [(b"grpc-encoding", b"gzip")])
        check(r["status"] not in (None, 0) or r["reset"] is not None,
              "gzip bomb (%d MiB inflated, %d KiB sent): refused (status %s %r)" % (
                  size // MiB, len(body) // 1024, r["status"], unpercent(r["message"])[:80]))
    for encoding in (b"deflate", b"snappy", b"identity-but-not"):
        r = send_raw_call(server.port, PLAN, grpc_message(b"\x78\x9c" + b"\0" * 100, compressed=True),
                          [(b"grpc-encoding", encoding)])
        check(r["status"] not in (None, 0) or r["reset"] is not None,
              "compressed with %s: refused (status %s)" % (encoding.decode(), r["status"]))


def probe_length_lie(server, checker):
    """A length prefix claiming 4 GiB, then up to 512 MiB of body sent within the windows graspd grants."""
    body = b"\0" * (512 * MiB)
    r = send_raw_call(server.port, PLAN, grpc_message(body, length=0xFFFFFFFF), time_limit=15.0)
    check(r["status"] == 8 or r["reset"] is not None or r["sent"] < 32 * MiB,
          "4 GiB length prefix: refused or starved (status %s, reset %s, %d MiB accepted)" % (
              r["status"], r["reset"], r["sent"] // MiB))
    r = send_raw_call(server.port, PLAN, grpc_message(b"\0" * (16 * MiB)), time_limit=15.0)
    check(r["status"] == 8 or r["reset"] is not None or r["sent"] <= 8 * MiB,
          "a 16 MiB message (over --max-message-bytes 4 MiB): RESOURCE_EXHAUSTED or starved of window "
          "(status %s, %d MiB accepted)" % (r["status"], r["sent"] // MiB))


def send_until_closed(h2, frames, batch):
    """Sends `frames` `batch` at a time until graspd closes the connection; returns how many were
    sent and the seconds it took."""
    start = time.monotonic()
    sent = 0
    try:
        for at in range(0, len(frames), batch):
            h2.send(*frames[at:at + batch])
            sent = min(len(frames), at + batch)
    except (ConnectionError, OSError):
        pass
    return sent, time.monotonic() - start


def closed_by_graspd(h2, seconds=10):
    """Reads until graspd closes the connection (True) or stays quiet with it open (False)."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        try:
            f = h2.read_frame(1)
        except socket.timeout:
            return False
        except (ConnectionError, OSError):
            return True
        if f is None:
            return True
    return False


def gate_closed(server, reason):
    """How many connection_closed lines the log has for `reason`, and the connections they count."""
    lines = [l for l in server.log_bytes().decode(errors="replace").splitlines()
             if "connection_closed" in l and ("reason=%s " % reason) in l]
    return len(lines), sum(int(l.rsplit("closed=", 1)[1].split()[0]) for l in lines)


def probe_stream_flood(server, checker):
    """One connection opening 20,000 streams with HEADERS only, never acknowledging graspd's
    SETTINGS (so gRPC's SETTINGS_MAX_CONCURRENT_STREAMS does not hold it): the gate closes it past
    4 x --max-streams-per-connection open streams. A burst within that bound keeps its connection."""
    h2 = RawH2(server.port)
    frames = [h2.headers_frame(PLAN)[1] for _ in range(20000)]
    sent, _ = send_until_closed(h2, frames, 500)
    closed = closed_by_graspd(h2)
    s = server.status()
    print("     stream flood: %d of 20000 HEADERS sent before the close, rss %.1f MiB" % (sent, s["rss"] / MiB))
    check(server.alive(), "stream flood: graspd alive")
    check(closed, "stream flood: graspd closed the connection (%d HEADERS sent)" % sent)
    check(gate_closed(server, "stream_flood")[0] >= 1, "stream flood: graspd logged connection_closed reason=stream_flood")
    checker.valid_plan("after the stream flood")
    h2.close()
    # 100 open streams (within 4 x 32) without acknowledging SETTINGS: the connection stays.
    h2 = RawH2(server.port)
    h2.send(*[h2.headers_frame(PLAN)[1] for _ in range(100)])
    check(not closed_by_graspd(h2, 2), "100 streams open, SETTINGS not acknowledged: the connection is kept")
    h2.close()
    # A client that acknowledges SETTINGS is held to SETTINGS_MAX_CONCURRENT_STREAMS.
    h2 = RawH2(server.port)
    limit = None
    end = time.monotonic() + 5
    while limit is None and time.monotonic() < end:
        f = h2.read_frame(1)
        if isinstance(f, SettingsFrame) and "ACK" not in f.flags:
            limit = f.settings.get(SettingsFrame.MAX_CONCURRENT_STREAMS)
    check(limit == 32, "SETTINGS_MAX_CONCURRENT_STREAMS is --max-streams-per-connection (%s)" % limit)
    h2.read_frame(1)  # graspd's ACK of our SETTINGS, most likely; either way it has our ACK now
    frames = [h2.headers_frame(PLAN)[1] for _ in range(200)]
    h2.send(*frames)
    resets = 0
    end = time.monotonic() + 5
    while time.monotonic() < end:
        try:
            f = h2.read_frame(0.5)
        except (socket.timeout, ConnectionError, OSError):
            break
        if f is None or isinstance(f, GoAwayFrame):
            break
        if isinstance(f, RstStreamFrame):
            resets += 1
    check(resets > 0 or h2.goaway is not None or h2.closed,
          "streams over the acknowledged limit are refused (resets %d, goaway %s, closed %s)" % (
              resets, h2.goaway, h2.closed))
    h2.close()


RESET_BURST, RESETS_PER_SECOND = 1000, 200  # graspd's connection gate


def probe_rapid_reset(server, checker):
    """HTTP/2 rapid reset: 20,000 HEADERS + RST_STREAM pairs, as fast as the socket takes them: the
    gate closes the connection once the client's resets outrun RESETS_PER_SECOND after a burst of
    RESET_BURST. 500 pairs (within the burst) keep their connection, however fast they come."""
    h2 = RawH2(server.port)
    batch = []
    for _ in range(20000):
        sid, frame = h2.headers_frame(PLAN)
        batch.append(frame)
        batch.append(RstStreamFrame(sid, error_code=8))
    sent, seconds = send_until_closed(h2, batch, 1000)
    closed = closed_by_graspd(h2)
    allowed = RESET_BURST + RESETS_PER_SECOND * seconds
    print("     rapid reset: %d of 20000 pairs sent in %.2f s before the close (%d allowed at that pace)" % (
        sent // 2, seconds, allowed))
    check(server.alive(), "rapid reset: graspd alive")
    # Closed unless the client was slow enough to stay within the rate (a count, not a clock: the
    # gate's allowance for the time the sending took).
    check(closed or 20000 <= allowed, "rapid reset: graspd closed the connection (%d pairs sent)" % (sent // 2))
    if closed:
        check(gate_closed(server, "rapid_reset")[0] >= 1, "rapid reset: graspd logged connection_closed reason=rapid_reset")
    checker.valid_plan("after rapid reset")
    h2.close()
    h2 = RawH2(server.port)
    batch = []
    for _ in range(500):
        sid, frame = h2.headers_frame(PLAN)
        batch += [frame, RstStreamFrame(sid, error_code=8)]
    h2.send(*batch)
    check(not closed_by_graspd(h2, 2), "500 HEADERS + RST_STREAM pairs (within the burst): the connection is kept")
    h2.close()


def probe_connection_flood(server, checker, count, max_connections, hosts, reason):
    """`count` TCP connections that send the preface and a SETTINGS frame, then nothing, from
    `hosts` loopback addresses in turn (127.0.0.3, 127.0.0.4, ...: on Linux all of 127/8 is
    loopback, each address another client host to graspd; the checker calls from 127.0.0.1).
    At most `max_connections` are held, every other closed at once with `reason` logged."""
    socks = []
    refused = 0
    for k in range(count):
        try:
            s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            s.settimeout(5)
            s.bind(("127.0.0.%d" % (3 + k % hosts), 0))
            s.connect(("127.0.0.1", server.port))
            s.sendall(PREFACE + SettingsFrame(0).serialize())
            socks.append(s)
        except OSError:
            refused += 1
    # graspd closes each connection over the limit as it accepts it: read until those closes have
    # all arrived (a bound on the wait, not a measure of it).
    closed = 0
    waiting = list(socks)
    end = time.monotonic() + 60
    while waiting and closed < len(socks) - max_connections and time.monotonic() < end:
        still = []
        for s in waiting:
            s.settimeout(0.0)
            try:
                chunk = s.recv(1 << 16)
                if not chunk:
                    closed += 1
                    continue
            except BlockingIOError:
                pass
            except OSError:  # reset: closed at once by graspd
                closed += 1
                continue
            still.append(s)
        waiting = still
        time.sleep(0.1)
    s = server.status()
    what = "connection flood from %d host%s" % (hosts, "s" if hosts > 1 else "")
    print("     %s: %d opened, %d refused, %d closed by graspd; graspd fds %d, rss %.1f MiB" % (
        what, len(socks), refused, closed, s["fds"], s["rss"] / MiB))
    # Three descriptors a connection: the client's socket and the two ends of its relay to gRPC.
    check(s["fds"] <= 3 * max_connections + 32, "%s: graspd holds at most %d connections (fds %d)" % (
        what, max_connections, s["fds"]))
    check(closed >= len(socks) - max_connections - 8, "%s: the connections over the limit are "
          "closed at once (%d of %d)" % (what, closed, len(socks)))
    check(gate_closed(server, reason)[0] >= 1, "%s: graspd logged connection_closed reason=%s" % (what, reason))
    checker_ok = checker.valid_plan("with %d idle connections open" % len(socks))
    for sock in socks:
        sock.close()
    return checker_ok


# A plan's answer (graspd's --max-solve-time 0.5 may stop a sanitizer build's solve short of
# OPTIMAL: still an answer with a plan, not an error).
ANSWERED = (pb.PLAN_STATUS_OPTIMAL, pb.PLAN_STATUS_FEASIBLE, pb.PLAN_STATUS_INCOMPLETE)


def probe_inline_hands(server, checker):
    """Six callers at once, each sending distinct ~1 MiB inline hands (the URDF padded with a comment),
    many times: parsed only once admitted."""
    errors = []
    planned, refused = [], []

    def caller(k):
        ch = grpc.insecure_channel(server.address)
        stub = pb_grpc.GraspPlannerServiceStub(ch)
        for n in range(8):
            pad = "<!-- %s -->" % ("".join(random.choice("abcdefgh") for _ in range(64)) * 15000)
            urdf = tri3_urdf.replace("<robot name=\"tri3\">", "<robot name=\"tri3\">" + pad, 1)
            request = pb.PlanGraspRequest()
            request.CopyFrom(paper)
            request.hand.CopyFrom(tri3_hand(urdf, hand_id="big-%d-%d" % (k, n)))
            try:
                answer = stub.PlanGrasp(request, timeout=60)
                if answer.status in ANSWERED:
                    planned.append(k)
                else:
                    errors.append("answered %s" % pb.PlanStatus.Name(answer.status))
            except grpc.RpcError as e:
                if e.code() == grpc.StatusCode.RESOURCE_EXHAUSTED:  # the queue full: a refusal, not a failure
                    refused.append(k)
                else:  # the hands are under --max-urdf-bytes: nothing else is expected
                    errors.append("%s %s" % (e.code(), e.details()))
        ch.close()

    threads = [threading.Thread(target=caller, args=(k,)) for k in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=300)
    print("     inline hands: %d planned, %d refused RESOURCE_EXHAUSTED, %d otherwise" % (
        len(planned), len(refused), len(errors)))
    check(not errors, "six callers of 1 MiB inline hands: every call planned or refused RESOURCE_EXHAUSTED (%s)"
          % errors[:3])
    check(len(set(planned)) == 6, "six callers of 1 MiB inline hands: each caller's hands planned (%d planned, "
          "callers %s)" % (len(planned), sorted(set(planned))))


def probe_unbounded_work(server, checker):
    """EvaluateDexterity with more wrenches than graspd's hull bound, and PlanGrasp with 1000 Ipopt
    starts and no limit: the first is refused before any work, the second stops at graspd's cap."""
    request = pb.EvaluateDexterityRequest(hand=pb.HandSource(hand_id="bh3"))
    request.palm_pose.position.z = 0.0
    request.palm_pose.orientation.w = 1.0
    for c in paper.contacts:
        contact = request.contacts.add()
        contact.CopyFrom(c)
        contact.normal.z = -1.0
    request.quality.friction_cone_edges = 64
    try:
        checker.stub.EvaluateDexterity(request, timeout=1)
        check(False, "3 contacts x 64 cone edges: refused")
    except grpc.RpcError as e:
        check(e.code() == grpc.StatusCode.INVALID_ARGUMENT and "quality.friction_cone_edges" in e.details(),
              "3 contacts x 64 cone edges: INVALID_ARGUMENT naming the field (%s)" % e.details())
    request = pb.PlanGraspRequest()
    request.CopyFrom(paper)
    request.options.num_starts = 1000
    request.options.solver = pb.SOLVER_IPOPT
    answers = []

    def plan():
        try:
            answers.append(checker.stub.PlanGrasp(request))  # no deadline, no budget
        except grpc.RpcError as e:
            answers.append(e)

    threads = [threading.Thread(target=plan) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    for a in answers:
        ok = isinstance(a, pb.PlanGraspResponse) and "--max-solve-time" in a.message
        check(ok, "1000 Ipopt starts without a limit: stopped at graspd's cap (%s)" % (
            a.message if isinstance(a, pb.PlanGraspResponse) else a))
    check(len(answers) == 2, "both capped calls answered")


def probe_timeouts(server, checker):
    """grpc-timeout values that overflow a nanosecond clock: no practical deadline, not DEADLINE_EXCEEDED."""
    for value in (b"2562047H", b"99999999H", b"99999999S", b"99999999M"):
        r = raw_call(server.port, PLAN, paper.SerializeToString(), extra=[(b"grpc-timeout", value)], timeout=60)
        answer = pb.PlanGraspResponse.FromString(r["data"][5:]) if r["status"] == 0 and len(r["data"]) > 5 else None
        check(r["status"] == 0 and answer is not None and answer.status == pb.PLAN_STATUS_OPTIMAL,
              "grpc-timeout %s: planned (status %s %r, reset %s)" % (
                  value.decode(), r["status"], unpercent(r["message"])[:60], r["reset"]))


def probe_text_fields(server, checker):
    """Text a client sends that reaches a message or the log: escaped and cut."""
    request = pb.PlanGraspRequest()
    request.CopyFrom(paper)
    request.hand.CopyFrom(tri3_hand(hand_id="evil\r\n2026-01-01 info rpc code=0\x1b[2J"))
    # An id is a name: graspd plans with it (what must hold is the log below, escaped).
    try:
        answer = checker.stub.PlanGrasp(request, timeout=30)
        check(answer.status in ANSWERED, "a hand id with CR LF and ESC: planned (%s)" % answer.message)
    except grpc.RpcError as e:
        check(False, "a hand id with CR LF and ESC: planned, not %s %s" % (e.code(), e.details()))
    # A 5,000-byte hand id reaches the log (the rpc line's hand field): cut at 1 KiB of its bytes,
    # with the length said.
    request = pb.PlanGraspRequest()
    request.CopyFrom(paper)
    request.hand.CopyFrom(tri3_hand(hand_id="h" * 5000))
    try:
        checker.stub.PlanGrasp(request, timeout=30)
    except grpc.RpcError as e:
        check(False, "a 5,000-byte hand id: planned, not %s" % e.code())
    fields = re.findall(rb"hand=\"?(h+)(\.\.\.\(\d+ bytes\))?", server.log_bytes())
    check(fields and all(len(f[0]) == 1024 and f[1] == b"...(5000 bytes)" for f in fields),
          "a 5,000-byte hand id: logged cut at 1,024 bytes, its length said (%s)" % [(len(f[0]), f[1]) for f in fields])
    huge = "f" * (3 * MiB)
    request = pb.PlanGraspRequest()
    request.CopyFrom(paper)
    request.contacts[0].finger = huge
    try:
        checker.stub.PlanGrasp(request, timeout=30)
        check(False, "a 3 MiB finger name: refused")
    except grpc.RpcError as e:
        details = e.details() or ""
        check(e.code() == grpc.StatusCode.INVALID_ARGUMENT and details.startswith("contacts[0].finger") and
              len(details) <= 1024, "a 3 MiB finger name: INVALID_ARGUMENT, message of %d bytes" % len(details))
    request = pb.PlanGraspRequest()
    request.CopyFrom(paper)
    request.contacts[0].finger = "th\x1bumb\r\n"
    try:
        checker.stub.PlanGrasp(request, timeout=30)
        check(False, "a finger name with control bytes: refused")
    except grpc.RpcError as e:
        # Refused naming the field, the name quoted with its bytes escaped.
        check(e.code() == grpc.StatusCode.INVALID_ARGUMENT and
              e.details().startswith("contacts[0].finger: unknown finger 'th\\x1bumb\\x0d\\x0a'"),
              "a finger name with control bytes: INVALID_ARGUMENT, escaped (%s %s)" % (e.code(), e.details()))
    # Landmarks whose pose is absurd: the error names the pose, not a derived contact.
    request = pb.PlanGraspRequest(hand=pb.HandSource(hand_id="bh3"))
    for k in range(21):
        request.human.landmarks.add(x=0.01 * (k % 5), y=0.02 * (k // 5), z=0.001 * k)
    request.human.landmarks_pose.position.x = 1e308
    request.human.landmarks_pose.orientation.w = 1.0
    try:
        checker.stub.PlanGrasp(request, timeout=30)
        check(False, "landmarks_pose 1e308: refused")
    except grpc.RpcError as e:
        check(e.code() == grpc.StatusCode.INVALID_ARGUMENT and
              e.details().startswith("human.landmarks_pose.position.x"), "landmarks_pose 1e308: %s" % e.details())
    log = server.log_bytes()
    longest = max(len(line) for line in log.split(b"\n"))
    check(not UNSAFE_LOG.search(log), "log: no raw control or non-ASCII byte")
    check(b"\r\n2026" not in log and longest <= 8192, "log: no injected line, longest line %d bytes" % longest)


def probe_garbage_body(server, checker):
    """Random bytes and truncated messages as request bodies: INVALID_ARGUMENT with a message, logged."""
    rng = random.Random(7)
    for path in (PLAN, EVALUATE, LIST):
        for n in range(5):
            body = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300)))
            r = raw_call(server.port, path, body, extra=[(b"x-request-id", b"garbage-%d" % n)])
            # Some random bytes are a valid message by chance (protobuf skips unknown fields).
            check(r["status"] in (0, 3, 5) and (r["status"] != 3 or unpercent(r["message"])),
                  "random body on %s: status %s %r" % (path.rsplit("/", 1)[1], r["status"],
                                                      unpercent(r["message"])[:70]))
    r = raw_call(server.port, PLAN, paper.SerializeToString()[:-7], extra=[(b"x-request-id", b"garbage-truncated")])
    check(r["status"] == 3 and "not readable as the request message" in unpercent(r["message"]),
          "truncated body: INVALID_ARGUMENT (%s %r)" % (r["status"], unpercent(r["message"])))
    log = server.log_bytes()
    check(b"request_id=garbage-truncated" in log, "the refused body has its log line")


def probe_sigterm_stream(server, checker):
    """SIGTERM while a stream is open and sending at 100 Hz: the stream ends UNAVAILABLE."""
    frames = []

    def requests():
        for k in range(2000):
            frame = pb.PlanGraspRequest()
            frame.CopyFrom(paper)
            frame.contacts[0].position.z += 0.0001 * (k % 10)
            frame.options.time_budget.FromMilliseconds(8)
            yield frame
            time.sleep(0.01)

    ch = grpc.insecure_channel(server.address)
    stub = pb_grpc.GraspPlannerServiceStub(ch)
    outcome = []

    def run():
        try:
            for answer in stub.StreamPlanGrasp(requests(), timeout=60):
                frames.append(answer)
                if len(frames) == 20:
                    server.proc.send_signal(signal.SIGTERM)
            outcome.append("OK")
        except grpc.RpcError as e:
            outcome.append(e.code())

    # After the floods graspd may still be refusing calls for a moment (gRPC's thread quota, busy
    # with the flood's leftover calls, more so on a loaded machine): a stream refused before its
    # first answer is opened again, a bounded number of times.
    for _ in range(50):
        outcome.clear()
        t = threading.Thread(target=run)
        t.start()
        t.join(timeout=90)
        if frames or outcome != [grpc.StatusCode.RESOURCE_EXHAUSTED]:
            break
        time.sleep(0.2)
    check(outcome == [grpc.StatusCode.UNAVAILABLE],
          "SIGTERM during an open stream: the stream ends UNAVAILABLE (%s, after %d answers)" % (outcome, len(frames)))
    try:
        code = server.proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        code = None
    check(code == 0, "graspd exits 0 after the drain (%r)" % code)
    ch.close()


def make_tls(workdir):
    key, cert = os.path.join(workdir, "key.pem"), os.path.join(workdir, "cert.pem")
    subprocess.run(["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", key, "-out", cert,
                    "-days", "2", "-subj", "/CN=localhost", "-addext", "subjectAltName=DNS:localhost,IP:127.0.0.1"],
                   check=True, capture_output=True)
    tokens = os.path.join(workdir, "tokens")
    open(tokens, "w").write("hostile-suite-token\n")
    return key, cert, tokens


def main():
    server_args = [] if os.environ.get("HOSTILE_BASELINE") else ["--max-solve-time", "0.5"] + os.environ.get("HOSTILE_ARGS", "").split()
    server = Graspd(*server_args)
    tls_server = None
    try:
        checker = Checker(server)
        checker.valid_plan("before the suite")
        time.sleep(0.5)
        idle = server.status()
        print("     idle: rss %.1f MiB, threads %d, fds %d" % (idle["rss"] / MiB, idle["threads"], idle["fds"]))
        probes = [("request ids", probe_request_ids), ("entity urdf", probe_entity_urdf),
                  ("compression bomb", probe_compression_bomb), ("length lie", probe_length_lie),
                  # --max-connections 512 from many hosts; --max-connections-per-peer 128 from one
                  ("connection flood", lambda s, c: probe_connection_flood(s, c, 1500, 512, 12, "too_many_connections")),
                  ("peer connection flood", lambda s, c: probe_connection_flood(s, c, 600, 128, 1, "too_many_from_peer")),
                  ("inline hands", probe_inline_hands), ("unbounded work", probe_unbounded_work),
                  ("timeouts", probe_timeouts), ("text fields", probe_text_fields),
                  ("garbage body", probe_garbage_body),
                  ("stream flood", probe_stream_flood), ("rapid reset", probe_rapid_reset)]
        for name, probe in probes:
            if only and not any(o in name for o in only.split(",")):
                continue
            print("---- %s" % name, flush=True)
            checker.reset_peak()
            faulthandler.dump_traceback_later(300, exit=True)  # a probe that hangs fails the suite, with its stack
            try:
                probe(server, checker)
            except Exception as e:  # a probe that breaks is a failure, not a crash of the suite
                check(False, "%s: the probe raised %r" % (name, e))
            if not checker.settle(name, idle):
                # graspd died: a failure; restart it for the next probes
                server.stop()
                server = Graspd(*server_args)
                checker = Checker(server, checker.dxt)
                time.sleep(0.5)
                idle = server.status()
        print("     suite peak RSS %.1f MiB (ceiling %d MiB)" % (checker.peak / MiB, RSS_CEILING // MiB))
        if not only or "tls" in only:
            print("---- tls", flush=True)
            key, cert, tokens = make_tls(server.dir)
            tls_server = Graspd("--tls-cert", cert, "--tls-key", key, "--auth-tokens", tokens)
            probe_request_ids_tls(tls_server, "hostile-suite-token")
            check(tls_server.alive(), "TLS server alive")
        if not only or "sigterm" in only:
            print("---- sigterm", flush=True)
            probe_sigterm_stream(server, checker)
    finally:
        server.stop()
        if tls_server:
            tls_server.stop()
    print("%d checks passed, %d failed" % (len(passes), len(failures)))
    for f in failures:
        print("FAILED: " + f)
    sys.exit(1 if failures else 0)


main()
