#!/usr/bin/python3
"""graspctl stream from a live source, against a real graspd.

A tracker pipes JSON lines (one frame [21][x, y, z] each) into `graspctl stream -`: each line must be
sent, and answered, while standard input stays open (graspctl once read all of it first). Checked
by writing one line, waiting for its answer on stdout, then the next. Also: the summary is the last
line of stderr and pure JSON; an idle source is not a timeout, a late answer is (exit 5); a malformed
line ends the stream with exit 2 naming the line; --repeat is refused for JSON lines; a recording
read from standard input works as from a file.

usage: stream_stdin_test.py GRASPD GRASPCTL LANDMARKS_JSON
"""
import json
import os
import select
import subprocess
import sys
import tempfile
import time

graspd, graspctl, landmarks = sys.argv[1:4]
failures = []


def check(condition, what):
    print(("ok   " if condition else "FAIL ") + what)
    if not condition:
        failures.append(what)


def start_graspd():
    port_file = os.path.join(tempfile.mkdtemp(prefix="graspplan-stream-"), "port")
    server = subprocess.Popen([graspd, "--listen", "127.0.0.1:0", "--port-file", port_file],
                              stderr=subprocess.DEVNULL)
    end = time.monotonic() + 60
    while not os.path.exists(port_file):
        if server.poll() is not None or time.monotonic() > end:
            sys.exit("graspd did not start")
        time.sleep(0.02)
    return server, "127.0.0.1:%d" % int(open(port_file).read())


def finish(process):
    """Closes its standard input and waits for it: (stdout, stderr)."""
    process.stdin.close()
    process.stdin = None
    return process.communicate(timeout=120)


def read_line(stream, seconds):
    """One line of `stream` within `seconds` (a bound only a stuck graspctl reaches), or None."""
    ready, _, _ = select.select([stream], [], [], seconds)
    return stream.readline() if ready else None


frames = json.load(open(landmarks))[:5]
server, address = start_graspd()
try:
    # Line by line, stdin open throughout; a generous frame budget so that each answer is OPTIMAL.
    ctl = subprocess.Popen([graspctl, "--server", address, "--timeout", "60", "stream", "-", "--hand", "bh3",
                            "--rate", "0", "--frame-budget", "30"],
                           stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    answered_one_by_one = True
    for i, frame in enumerate(frames):
        ctl.stdin.write(json.dumps(frame) + "\n")
        ctl.stdin.flush()
        line = read_line(ctl.stdout, 120)
        if line is None:
            answered_one_by_one = False
            break
        answer = json.loads(line)["answer"]
        check(answer.get("frame", 0) == i and answer["status"] == "PLAN_STATUS_OPTIMAL",
              "line %d answered (%s) before the next was written" % (i, answer["status"]))
    check(answered_one_by_one, "every line answered while standard input stayed open")
    out, err = finish(ctl)
    check(ctl.returncode == 0, "exit 0: every answer OPTIMAL (%d: %s)" % (ctl.returncode, err.strip()[-300:]))
    last = err.strip().splitlines()[-1]
    summary = json.loads(last)
    check(summary["frames"] == len(frames) and summary["answered"] == len(frames),
          "the summary, the last line of stderr, is pure JSON: %s" % last)

    # A live source that pauses longer than --timeout with nothing owed: no timeout.
    ctl = subprocess.Popen([graspctl, "--server", address, "--timeout", "0.5", "stream", "-", "--hand", "bh3",
                            "--rate", "0", "--frame-budget", "30"],
                           stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    ctl.stdin.write(json.dumps(frames[0]) + "\n")
    ctl.stdin.flush()
    first = read_line(ctl.stdout, 120)
    check(first is not None, "the first frame answered")
    # Wait, with nothing owed, until graspctl has had twice its --timeout to give up (it must not).
    gone = select.select([ctl.stderr], [], [], 1.5)[0]
    check(not gone and ctl.poll() is None, "still streaming after an idle 1.5 s (--timeout 0.5 s)")
    ctl.stdin.write(json.dumps(frames[1]) + "\n")
    out, err = finish(ctl)
    check(ctl.returncode == 0 and json.loads(err.strip().splitlines()[-1])["answered"] == 2,
          "both frames answered after the pause (%d: %s)" % (ctl.returncode, err.strip()[-200:]))

    # An answer owed and late: the certificate with 20,000 boxes takes far longer than 50 ms, so the
    # stream is cancelled --timeout after the frame was sent: exit 5 (no answer), the summary last.
    template = os.path.join(tempfile.mkdtemp(prefix="graspplan-stream-"), "certify.json")
    with open(template, "w") as f:
        json.dump({"hand": {"hand_id": "bh3"}, "options": {"certify": True, "max_bound_boxes": 20000}}, f)
    r = subprocess.run([graspctl, "--server", address, "--timeout", "0.05", "stream", "-", "--template", template,
                        "--rate", "0"],
                       input=json.dumps(frames[0]) + "\n", capture_output=True, text=True, timeout=120)
    late = r.stderr.strip().splitlines()
    check(r.returncode == 5 and "no answer within --timeout 0.05 s" in r.stderr,
          "an answer later than --timeout: exit 5 (%d: %s)" % (r.returncode, r.stderr.strip()[-300:]))
    check(json.loads(late[-1])["frames"] == 1 and json.loads(late[-1])["answered"] == 0,
          "its summary: one frame sent, none answered")

    # A malformed line: exit 2, the line named; the frames before it answered.
    text = json.dumps(frames[0]) + "\n\n" + "[[1, 2]]\n" + json.dumps(frames[1]) + "\n"
    r = subprocess.run([graspctl, "--server", address, "stream", "-", "--hand", "bh3", "--rate", "0"],
                       input=text, capture_output=True, text=True, timeout=120)
    check(r.returncode == 2 and "-: line 3: a landmark is not [x, y, z]" in r.stderr,
          "a malformed line: exit 2 naming line 3 (%d: %s)" % (r.returncode, r.stderr.strip()[-300:]))
    check(len(r.stdout.splitlines()) == 1, "the frame before it answered, none after")
    r = subprocess.run([graspctl, "--server", address, "stream", "-", "--hand", "bh3", "--repeat", "2"],
                       input=json.dumps(frames[0]) + "\n", capture_output=True, text=True, timeout=120)
    check(r.returncode == 2 and "--repeat" in r.stderr, "--repeat with JSON lines: exit 2")

    # A recording (one JSON array) on standard input, as from a file.
    r = subprocess.run([graspctl, "--server", address, "stream", "-", "--hand", "bh3", "--rate", "0",
                        "--frame-budget", "30"],
                       input=json.dumps(frames, indent=1), capture_output=True, text=True, timeout=120)
    check(r.returncode == 0 and len(r.stdout.splitlines()) == len(frames),
          "a recording on standard input: %d answers (%d: %s)" % (len(r.stdout.splitlines()), r.returncode,
                                                                   r.stderr.strip()[-200:]))
finally:
    server.terminate()
    server.wait(timeout=60)

print("%d failure(s)" % len(failures))
sys.exit(1 if failures else 0)
