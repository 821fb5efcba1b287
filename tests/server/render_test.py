#!/usr/bin/python3
"""graspctl render against a real graspd: plans the paper scenario and draws the answer.

Modes:
  paper  the SVG parses and holds, in each of its four views, both postures of the hand (links,
         joints and fingertips per finger of the hand as ListHands describes it, the palm and its
         frame's axes), the request's contacts and its sphere; in the front view the optimum's
         fingertips are on their contacts (1e-6 m through the drawing scale) and the contacts are
         where the world puts them; the title carries the response's status and DXTs; the
         optimum's link capsules are drawn at their radius, none marked as penetrating the object;
         the object-blind answer (the request without its object) drawn with the object marks
         the capsules that penetrate it, at their deepest points.
  bad    bad inputs end with exit code 2 and a message naming the problem, never a crash.
  png    --png writes a PNG of the picture's size; exit 77 (skipped) without rsvg-convert or chromium.

usage: render_test.py MODE GRASPD GRASPCTL REQUEST_JSON HANDS_DIR
"""
import json
import math
import os
import shutil
import struct
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET

mode, graspd, graspctl, request_file, hands_dir = sys.argv[1:6]
SVG = "{http://www.w3.org/2000/svg}"

failures = []


def check(condition, what):
    print(("ok   " if condition else "FAIL ") + what)
    if not condition:
        failures.append(what)


# graspctl's own deadline is raised for the plans: under a sanitizer the object-aware free plan
# outlasts its default.
def run(args, **kwargs):
    return subprocess.run([graspctl] + args, capture_output=True, text=True, timeout=150, **kwargs)


def classes(element):
    return set(element.get("class", "").split())


def find(view, *wanted):
    """Elements of a view whose class holds every word of `wanted`."""
    return [e for e in view.iter() if set(wanted) <= classes(e)]


def points(polyline):
    return [tuple(float(v) for v in p.split(",")) for p in polyline.get("points").split()]


def translate(element):
    text = element.get("transform")
    assert text.startswith("translate(") and text.endswith(")"), text
    x, y = text[len("translate("):-1].split()
    return float(x), float(y)


workdir = tempfile.mkdtemp(prefix="graspctl-render-")
port_file = os.path.join(workdir, "port")
log = open(os.path.join(workdir, "graspd.stderr"), "w")
server = subprocess.Popen([graspd, "--listen", "127.0.0.1:0", "--port-file", port_file], stderr=log)
try:
    deadline = time.monotonic() + 30
    while not os.path.exists(port_file) and time.monotonic() < deadline and server.poll() is None:
        time.sleep(0.01)
    address = "127.0.0.1:%d" % int(open(port_file).read())
    plan = run(["--server", address, "--timeout", "110", "plan", request_file])
    check(plan.returncode == 0, "graspctl plan exit 0 (%s)" % plan.stderr.strip())
    response_file = os.path.join(workdir, "response.json")
    with open(response_file, "w") as f:
        f.write(plan.stdout)
    response = json.loads(plan.stdout)
    request = json.load(open(request_file))
    svg_file = os.path.join(workdir, "grasp.svg")

    if mode == "paper":
        hands = json.loads(run(["--server", address, "hands"]).stdout)["hands"]
        hand = next(h for h in hands if h["id"] == request["hand"]["hand_id"])
        fingers = {f["name"]: f["joints"] for f in hand["fingers"]}
        check(len(fingers) == 3 and all(len(j) == 3 for j in fingers.values()), "bh3: 3 fingers of 3 joints")

        out = run(["render", response_file, "--request", request_file, "--out", svg_file])
        check(out.returncode == 0, "graspctl render exit 0 (%s)" % out.stderr.strip())
        root = ET.parse(svg_file).getroot()  # raises if the SVG is not well-formed
        check(root.tag == SVG + "svg" and root.get("version") == "1.1", "an SVG 1.1 document")
        text = open(svg_file).read()
        check("href" not in text and "url(" not in text and "@import" not in text, "no external resources")

        title = next(e for e in root.iter() if e.get("id") == "title").text
        expected = "DXT %.6g (initial DXT %.6g)" % (response["dexterity"], response["initial_dexterity"])
        check(expected in title and response["status"] in title and "bh3" in title,
              "title '%s' holds '%s' and the status" % (title, expected))
        check(float(root.get("data-dexterity")) == response["dexterity"], "data-dexterity is the response's")

        views = {e.get("id"): e for e in root.iter(SVG + "g") if "view" in classes(e)}
        check(sorted(views) == ["view-front", "view-oblique", "view-side", "view-top"],
              "four views: %s" % sorted(views))
        scales = {float(v.get("data-px-per-m")) for v in views.values()}
        check(len(scales) == 1, "one scale for every view")
        scale = scales.pop()
        contacts = {c["finger"]: c["position"] for c in request["contacts"]}
        sphere = request["object"]["shapes"][0]["sphere"]
        radius = {f["name"]: f["link_radius"] for f in hand["fingers"]}
        check(all(r > 0 for r in radius.values()), "ListHands gives every finger's link radius: %s" % radius)

        for name, view in sorted(views.items()):
            for which in ("optimum", "initial"):
                links = find(view, "link", which)
                check(sorted(l.get("data-finger") for l in links) == sorted(fingers),
                      "%s %s: one link polyline per finger" % (name, which))
                for link in links:
                    check(len(points(link)) == len(fingers[link.get("data-finger")]) + 1,
                          "%s %s %s: the polyline runs through every joint to the tip"
                          % (name, which, link.get("data-finger")))
                joints = find(view, "joint", which)
                for finger, names in fingers.items():
                    drawn = [j.get("data-joint") for j in joints if j.get("data-finger") == finger]
                    check(sorted(drawn) == sorted(names), "%s %s %s: joints %s" % (name, which, finger, drawn))
                check(len(joints) == sum(len(j) for j in fingers.values()), "%s %s: no other joint" % (name, which))
                tips = find(view, "fingertip", which)
                check(sorted(t.get("data-finger") for t in tips) == sorted(fingers),
                      "%s %s: one fingertip per finger" % (name, which))
                check(len(find(view, "palm", which)) == 1, "%s %s: the palm" % (name, which))
                for axis in ("axis-x", "axis-y", "axis-z"):
                    check(len(find(view, "axis", axis, which)) == 1, "%s %s: palm frame %s" % (name, which, axis))
            drawn_contacts = find(view, "contact")
            check(sorted(c.get("data-finger") for c in drawn_contacts) == sorted(contacts),
                  "%s: the request's %d contacts" % (name, len(contacts)))
            spheres = find(view, "object", "sphere")
            check(len(spheres) == 1 and abs(float(spheres[0].get("r")) - sphere["radius"] * scale) < 1e-3,
                  "%s: the sphere, radius %g m at the view's scale" % (name, sphere["radius"]))
            # bh3: the lateral and first flexion joints share an origin, so two capsules a finger.
            capsules = find(view, "link-capsule")
            check(sorted(c.get("data-finger") for c in capsules) == sorted(2 * list(fingers)),
                  "%s: two link capsules per finger" % name)
            check(all(abs(float(c.get("stroke-width")) - 2 * radius[c.get("data-finger")] * scale) < 1e-3
                      for c in capsules), "%s: each capsule drawn at its diameter" % name)
            check(not find(view, "penetration"), "%s: no link of the object-aware answer penetrates" % name)

        # Front view (x right, z up): the optimum's fingertips on their contacts, the contacts
        # where the world puts them relative to each other, the start's palm elsewhere (the
        # mapping's start puts the fingertips on the contacts too, with joints beyond their limits).
        front = views["view-front"]
        marks = {c.get("data-finger"): translate(c) for c in find(front, "contact")}
        for tip in find(front, "fingertip", "optimum"):
            finger = tip.get("data-finger")
            distance = math.hypot(float(tip.get("cx")) - marks[finger][0], float(tip.get("cy")) - marks[finger][1])
            check(distance / scale <= 1e-6, "front: the optimum's %s fingertip is on its contact (%.2g m)"
                  % (finger, distance / scale))
        # (bh3's palm frame is its palm link's: the axes start at the response's palm poses.)
        origins = [float(find(front, "axis", "axis-x", which)[0].get("x1")) for which in ("optimum", "initial")]
        palm_x = [response[p]["position"].get("x", 0) for p in ("palm_pose", "initial_palm_pose")]
        check(abs(palm_x[1] - palm_x[0]) > 1e-3 and
              abs((origins[1] - origins[0]) / scale - (palm_x[1] - palm_x[0])) <= 1e-6,
              "front: the start's palm frame is %.4g m from the optimum's in x, as in the response"
              % (palm_x[1] - palm_x[0]))
        a, b = sorted(contacts)[:2]
        world = (contacts[b].get("x", 0) - contacts[a].get("x", 0), contacts[b].get("z", 0) - contacts[a].get("z", 0))
        drawn = ((marks[b][0] - marks[a][0]) / scale, -(marks[b][1] - marks[a][1]) / scale)
        check(math.hypot(world[0] - drawn[0], world[1] - drawn[1]) <= 1e-6,
              "front: contacts %s and %s are %s m apart in x and z, drawn %s" % (a, b, world, drawn))

        # The object-aware answer keeps every link out: OPTIMAL, every clearance >= -1e-6 m.
        check(response["status"] == "PLAN_STATUS_OPTIMAL" and response["clearance"] >= -1e-6 and
              all(f["clearance"] >= -1e-6 for f in response["fingers"]),
              "the object-aware answer: OPTIMAL, clearances %s" % [f["clearance"] for f in response["fingers"]])
        # Without the object, the object-blind plan: more dexterous, and through the sphere; drawn
        # with the object, a penetration mark per penetrating capsule, where the blind plan's
        # links are deepest.
        without = dict(request)
        del without["object"]
        plain = run(["--server", address, "--timeout", "110", "plan", "-"], input=json.dumps(without))
        check(plain.returncode == 0, "the plan without the object (%s)" % plain.stderr.strip())
        blind = json.loads(plain.stdout)
        check(blind["dexterity"] > response["dexterity"] and "clearance" not in blind,
              "the object-blind answer: DXT %g > %g, no clearance" % (blind["dexterity"], response["dexterity"]))
        blind_file = os.path.join(workdir, "blind.response.json")
        open(blind_file, "w").write(plain.stdout)
        out = run(["render", blind_file, "--request", request_file, "--out", "-"])
        check(out.returncode == 0, "render the blind answer with the object (%s)" % out.stderr.strip())
        blind_root = ET.fromstring(out.stdout)
        for view in (e for e in blind_root.iter(SVG + "g") if "view" in classes(e)):
            marks = find(view, "penetration")
            check(len(marks) >= 1 and all(float(m.get("data-depth")) > 0 for m in marks),
                  "%s: the blind answer's penetrating capsules marked (%d)" % (view.get("id"), len(marks)))

        # A free orientation's answer: the subtitle says how far the palm turned, and the optimum's
        # fingertips are on the contacts in every view (the turned palm drawn as answered).
        check("turned" not in next(e for e in root.iter() if e.get("id") == "subtitle").text,
              "a fixed orientation's picture says nothing of turning")
        free = dict(request)
        free["options"] = dict(request["options"], orientation_mode="ORIENTATION_MODE_FREE", max_orientation_change=0.3)
        free_file = os.path.join(workdir, "free.request.json")
        json.dump(free, open(free_file, "w"))
        free_plan = run(["--server", address, "--timeout", "110", "plan", free_file])
        check(free_plan.returncode == 0, "graspctl plan, free orientation (%s)" % free_plan.stderr.strip())
        free_response = json.loads(free_plan.stdout)
        check(0 < free_response["orientation_change"] <= 0.3 + 1e-9, "the free answer turned within 0.3 rad")
        free_response_file = os.path.join(workdir, "free.response.json")
        open(free_response_file, "w").write(free_plan.stdout)
        out = run(["render", free_response_file, "--request", free_file, "--out", "-"])
        check(out.returncode == 0, "render the free answer (%s)" % out.stderr.strip())
        free_root = ET.fromstring(out.stdout)
        subtitle = next(e for e in free_root.iter() if e.get("id") == "subtitle").text
        check("turned %.3g rad" % free_response["orientation_change"] in subtitle,
              "the subtitle '%s' gives the orientation change" % subtitle)
        for view in (e for e in free_root.iter(SVG + "g") if "view" in classes(e)):
            marks = {c.get("data-finger"): translate(c) for c in find(view, "contact")}
            for tip in find(view, "fingertip", "optimum"):
                finger = tip.get("data-finger")
                distance = math.hypot(float(tip.get("cx")) - marks[finger][0], float(tip.get("cy")) - marks[finger][1])
                check(distance / scale <= 1e-6, "%s: the free optimum's %s fingertip is on its contact"
                      % (view.get("id"), finger))

        # Without --request (the documented `graspctl render RESPONSE.json --out grasp.svg`): the hand
        # is the one the response's hand_id names, with the response's joints; everything of the
        # hand is drawn, no contacts and no object.
        check(response.get("hand_id") == "bh3", "the response names its hand: %s" % response.get("hand_id"))
        out = run(["render", response_file, "--out", "-"])
        check(out.returncode == 0 and "hand 'bh3' (by the response's hand_id and joints)" in out.stderr,
              "render without --request (%d: %s)" % (out.returncode, out.stderr.strip()))
        alone = ET.fromstring(out.stdout)
        alone_views = [e for e in alone.iter(SVG + "g") if "view" in classes(e)]
        check(len(alone_views) == 4, "without --request: four views")
        for view in alone_views:
            check(len(find(view, "link", "optimum")) == len(fingers) and len(find(view, "fingertip", "initial")) ==
                  len(fingers) and not find(view, "contact") and not find(view, "object"),
                  "%s without --request: the hand in both postures, no contact, no object" % view.get("id"))

        # An answer without hand_id matches by joints alone: bh3 and bh3-paper share their joint
        # names, so it is ambiguous and says which hands it could be.
        anonymous = dict(response)
        anonymous.pop("hand_id", None)
        anonymous_file = os.path.join(workdir, "anonymous.response.json")
        json.dump(anonymous, open(anonymous_file, "w"))
        out = run(["render", anonymous_file, "--out", "-"])
        check(out.returncode == 2 and "the hands bh3, bh3-paper all have these joints; give --request" in out.stderr,
              "an answer without hand_id whose joints two hands share (%d: %s)" % (out.returncode, out.stderr.strip()))

        # A box instead of the sphere: its twelve edges in every view.
        boxed = dict(request)
        boxed["object"] = {"shapes": [{"box": {"pose": {"position": {"z": 0.04}}, "size": {"x": 0.06, "y": 0.05, "z": 0.08}}}]}
        boxed_file = os.path.join(workdir, "boxed.request.json")
        json.dump(boxed, open(boxed_file, "w"))
        out = run(["render", response_file, "--request", boxed_file, "--out", "-"])
        check(out.returncode == 0, "render with a box (%s)" % out.stderr.strip())
        root = ET.fromstring(out.stdout)
        for view in (e for e in root.iter(SVG + "g") if "view" in classes(e)):
            check(len(find(view, "object", "box-edge")) == 12 and not find(view, "sphere"),
                  "%s: the box's 12 edges" % view.get("id"))

    elif mode == "bad":
        def expect_error(args, message, what, **kwargs):
            out = run(["render"] + args, **kwargs)
            check(out.returncode == 2 and message in out.stderr and "Traceback" not in out.stderr,
                  "%s: exit 2 with '%s' (got %d: %s)" % (what, message, out.returncode, out.stderr.strip()))

        def write(name, value):
            path = os.path.join(workdir, name)
            with open(path, "w") as f:
                f.write(value if isinstance(value, str) else json.dumps(value))
            return path

        ok = ["--request", request_file, "--out", svg_file]
        expect_error([os.path.join(workdir, "missing.json")] + ok, "cannot read", "missing response file")
        expect_error([response_file, "--request", os.path.join(workdir, "missing.json"), "--out", svg_file],
                     "cannot read", "missing request file")
        expect_error([write("text.json", "{not json")] + ok, "not a graspplan.v1.PlanGraspResponse in proto3 JSON",
                     "response not JSON")
        expect_error([response_file, "--request", write("r.json", dict(request, hand={"hand_id": "robot9"})),
                      "--out", svg_file], "hand.hand_id: no hand 'robot9'", "unknown hand id")
        short = dict(response, joints=response["joints"][:-1])
        expect_error([write("short.json", short)] + ok, "joints: missing joint '%s'" % response["joints"][-1]["name"],
                     "a joint missing")
        renamed = json.loads(json.dumps(response))
        renamed["initial_joints"][0]["name"] = "elbow"
        expect_error([write("renamed.json", renamed)] + ok, "initial_joints[0].name: unknown joint 'elbow'",
                     "a joint the hand does not have")
        moved = json.loads(json.dumps(response))
        moved["joints"][1]["position"] += 0.2
        expect_error([write("moved.json", moved)] + ok, "tip_position", "joints that put the fingertips elsewhere")
        unknown = json.loads(json.dumps(response))
        for j in unknown["joints"]:
            j["name"] = "x_" + j["name"]
        expect_error([write("unknown.json", unknown), "--out", svg_file],
                     "joints: no known hand has exactly these joints; give --request",
                     "no --request and joints of no known hand")
        # The response of another hand: the D'Claw's request from the hands directory.
        dclaw = dict(request, hand={"hand_id": "dclaw"})
        expect_error([response_file, "--request", write("dclaw.json", dclaw), "--out", svg_file, "--hands-dir",
                      hands_dir], "contacts[0].finger: unknown finger", "a request of another hand")
        expect_error([response_file, "--request", request_file, "--out", svg_file, "--hands-dir",
                      os.path.join(workdir, "nowhere")], "--hands-dir", "a missing hands directory")
        bad_sphere = json.loads(json.dumps(request))
        bad_sphere["object"]["shapes"][0]["sphere"]["radius"] = -1
        expect_error([response_file, "--request", write("bad_sphere.json", bad_sphere), "--out", svg_file],
                     "object.shapes[0].sphere.radius: expected > 0 m", "a negative sphere radius")
        old = json.loads(json.dumps(request))
        old["display_object"] = old.pop("object")["shapes"][0]
        expect_error([response_file, "--request", write("old.json", old), "--out", svg_file],
                     "display_object", "a request with the replaced display_object field")
        expect_error([response_file] + ok[:2] + ["--out", os.path.join(workdir, "nowhere", "x.svg")],
                     "cannot write", "an unwritable output")
        expect_error([response_file, "--request", "-", "--out", svg_file], "not a graspplan.v1.PlanGraspRequest",
                     "an empty request on standard input", input="")
        expect_error(["-", "--request", "-", "--out", svg_file], "cannot both be standard input", "two standard inputs")
        # Without a converter on PATH, --png says so (the SVG is still written).
        empty = tempfile.mkdtemp(dir=workdir)
        if os.path.exists(svg_file):
            os.remove(svg_file)
        expect_error([response_file] + ok + ["--png", os.path.join(workdir, "x.png")], "rsvg-convert",
                     "--png without a converter", env=dict(os.environ, PATH=empty))
        check(os.path.exists(svg_file), "the SVG is written all the same")

    elif mode == "png":
        if shutil.which("rsvg-convert") is None and shutil.which("chromium") is None:
            print("skipped: neither rsvg-convert nor chromium on PATH")
            sys.exit(77)
        png = os.path.join(workdir, "grasp.png")
        out = run(["render", response_file, "--request", request_file, "--out", svg_file, "--png", png])
        check(out.returncode == 0, "render --png exit 0 (%s)" % out.stderr.strip())
        data = open(png, "rb").read() if os.path.exists(png) else b""
        check(data[:8] == b"\x89PNG\r\n\x1a\n", "a PNG file")
        root = ET.parse(svg_file).getroot()
        if len(data) >= 24:
            width, height = struct.unpack(">II", data[16:24])
            check((width, height) == (int(root.get("width")), int(root.get("height"))),
                  "the PNG is %dx%d, the picture's size" % (width, height))
    else:
        sys.exit("unknown mode " + mode)
finally:
    server.terminate()
    try:
        server.wait(timeout=30)
    except subprocess.TimeoutExpired:
        server.kill()
    log.close()

if failures:
    print("%d check(s) failed" % len(failures))
    print(open(os.path.join(workdir, "graspd.stderr")).read())
    sys.exit(1)
shutil.rmtree(workdir, ignore_errors=True)
print("all checks passed")
