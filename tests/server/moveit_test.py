#!/usr/bin/python3
"""graspctl plan --format moveit against a real graspd: the YAML read back (PyYAML) is a list of
moveit_msgs/msg/Grasp with exactly that message's fields and types, and every number in it is the
JSON response's own (graspctl plan's default format, the same request).

Cases: the built-in bh3 on the paper scenario (fixed orientation, the default pre-grasp; then with
max_grasps 8 and the orientation free, until a case with alternatives); the Barrett hand of the
hands directory (its coupled joints, ListHands' source_joint, must be left out of the postures) on a
request made from its own forward kinematics (EvaluateDexterity's tips); an inline description
(the coupling read from the request itself); pre_grasp_distance 0 (no pre-grasp point); an
UNREACHABLE answer (an empty list) and bad command lines.

usage: moveit_test.py GRASPD GRASPCTL HANDS_DIR PAPER_REQUEST_JSON
"""
import copy
import json
import math
import os
import subprocess
import sys
import tempfile
import time

import yaml

graspd, graspctl, hands_dir, paper_file = sys.argv[1:5]
failures = []


def check(condition, what):
    print(("ok   " if condition else "FAIL ") + what)
    if not condition:
        failures.append(what)


def close(a, b, tol=0.0):
    return abs(a - b) <= tol


# The fields of moveit_msgs/msg/Grasp and of the messages inside it, with their YAML types.
TIME = {"sec": int, "nanosec": int}
HEADER = {"stamp": TIME, "frame_id": str}
VECTOR3 = {"x": float, "y": float, "z": float}
POINT = {"positions": list, "velocities": list, "accelerations": list, "effort": list, "time_from_start": TIME}
TRAJECTORY = {"header": HEADER, "joint_names": list, "points": list}
POSE_STAMPED = {"header": HEADER, "pose": {"position": VECTOR3, "orientation": {"x": float, "y": float, "z": float,
                                                                                "w": float}}}
TRANSLATION = {"direction": {"header": HEADER, "vector": VECTOR3}, "desired_distance": float, "min_distance": float}
GRASP = {"id": str, "pre_grasp_posture": TRAJECTORY, "grasp_posture": TRAJECTORY, "grasp_pose": POSE_STAMPED,
         "grasp_quality": float, "pre_grasp_approach": TRANSLATION, "post_grasp_retreat": TRANSLATION,
         "post_place_retreat": TRANSLATION, "max_contact_force": float, "allowed_touch_objects": list}


def shaped(value, shape, where):
    """True when value has exactly shape's fields, recursively, with their types."""
    if isinstance(shape, dict):
        if not isinstance(value, dict) or set(value) != set(shape):
            print("     %s: fields %s, expected %s" % (where, sorted(value) if isinstance(value, dict) else value,
                                                       sorted(shape)))
            return False
        return all(shaped(value[k], shape[k], where + "." + k) for k in shape)
    if shape is float and isinstance(value, bool):
        return False
    if not isinstance(value, shape):
        print("     %s: %r is not %s" % (where, value, shape.__name__))
        return False
    return True


def run(args, stdin=None):
    return subprocess.run([graspctl, "--server", address, "--timeout", "110"] + args, capture_output=True, text=True,
                          timeout=150, input=stdin)


def plan_both(name, request, frame_id="world", extra=()):
    """The JSON response and the MoveIt YAML of one request; None, None on failure. Every request
    gets a 50 s budget, so that graspd's 5 s cap on a solve without one (--max-solve-time) never
    cuts a plan short, however slow the build (a sanitizer's is ~10 times slower)."""
    request = copy.deepcopy(request)
    request.setdefault("options", {})["time_budget"] = "50s"
    path = os.path.join(workdir, name + ".json")
    with open(path, "w") as f:
        json.dump(request, f)
    as_json = run(["plan", path])
    as_yaml = run(["plan", "--format", "moveit", "--frame-id", frame_id] + list(extra) + [path])
    check(as_json.returncode == as_yaml.returncode,
          "%s: the same exit code in both formats (%d, %d: %s)" % (name, as_json.returncode, as_yaml.returncode,
                                                                   as_yaml.stderr.strip()))
    try:
        response = json.loads(as_json.stdout)
        grasps = yaml.safe_load(as_yaml.stdout)
    except (ValueError, yaml.YAMLError) as e:
        check(False, "%s: both outputs parse (%s)" % (name, e))
        return None, None
    return response, grasps


def quaternion_matrix(q):
    x, y, z, w = q["x"], q["y"], q["z"], q["w"]
    n = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    return [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]


def check_grasps(name, request, response, grasps, hand, frame_id="world", touch=()):
    """Every Grasp against the response, field by field."""
    independent = [j["name"] for j in hand["joints"] if not j.get("source_joint")]
    usable = response["status"] in ("PLAN_STATUS_OPTIMAL", "PLAN_STATUS_FEASIBLE")
    answers = ([response] + response.get("alternatives", [])) if usable else []
    check(isinstance(grasps, list) and len(grasps) == len(answers),
          "%s: %d grasps for %d usable answers" % (name, len(grasps) if isinstance(grasps, list) else -1, len(answers)))
    if not isinstance(grasps, list):
        return
    distance = request.get("options", {}).get("pre_grasp_distance", 0.02)
    for k, (grasp, answer) in enumerate(zip(grasps, answers)):
        where = "%s grasp %d" % (name, k)
        if not shaped(grasp, GRASP, where):
            check(False, where + ": the fields and types of moveit_msgs/msg/Grasp")
            continue
        check(grasp["id"] == "%s/%d" % (hand["id"], k), where + ": id " + grasp["id"])
        joints = {j["name"]: j["position"] for j in answer["joints"]}
        posture = grasp["grasp_posture"]
        check(posture["joint_names"] == independent, where + ": grasp_posture names the independent joints in order")
        check(len(posture["points"]) == 1 and shaped(posture["points"][0], POINT, where + ".point"),
              where + ": grasp_posture has one point")
        check(all(isinstance(v, float) for v in posture["points"][0]["positions"]),
              where + ": every position reads back as a float")
        check([joints[n] for n in independent] == posture["points"][0]["positions"],
              where + ": grasp_posture positions are the response's, to the bit")
        check(posture["points"][0]["time_from_start"] == {"sec": 1, "nanosec": 0}, where + ": time_from_start 1 s")
        pre = answer.get("pre_grasp")
        pre_posture = grasp["pre_grasp_posture"]
        check(pre_posture["joint_names"] == independent, where + ": pre_grasp_posture names the independent joints")
        if pre is not None:
            pre_joints = {j["name"]: j["position"] for j in pre["joints"]}
            check(len(pre_posture["points"]) == 1 and
                  [pre_joints[n] for n in independent] == pre_posture["points"][0]["positions"],
                  where + ": pre_grasp_posture is the response's pre-grasp, to the bit")
            w = pre["approach_direction"]
            approach = grasp["pre_grasp_approach"]["direction"]["vector"]
            retreat = grasp["post_grasp_retreat"]["direction"]["vector"]
            check(all(approach[a] == -w[a] and retreat[a] == w[a] for a in "xyz"),
                  where + ": approach against, retreat along the response's approach_direction")
            # The place retreat: the same withdrawal in the palm link frame (Rᵀ w).
            R = quaternion_matrix(answer["palm_pose"]["orientation"])
            place = grasp["post_place_retreat"]["direction"]["vector"]
            w_L = [sum(R[b][a] * w["xyz"[b]] for b in range(3)) for a in range(3)]
            check(all(close(place["xyz"[a]], w_L[a], 1e-12) for a in range(3)), where + ": post_place_retreat is Rᵀ w")
            for t in ("pre_grasp_approach", "post_grasp_retreat", "post_place_retreat"):
                check(grasp[t]["desired_distance"] == distance and grasp[t]["min_distance"] == 0.5 * distance,
                      where + ": %s distances %g and half" % (t, distance))
        else:
            check(pre_posture["points"] == [], where + ": no pre-grasp, no pre_grasp_posture point")
            check(grasp["pre_grasp_approach"]["desired_distance"] == 0.0, where + ": no pre-grasp, no approach")
        check(grasp["post_place_retreat"]["direction"]["header"]["frame_id"] == hand["palm_link"],
              where + ": post_place_retreat in the palm link frame")
        for t in ("pre_grasp_posture", "grasp_posture", "grasp_pose"):
            check(grasp[t]["header"]["frame_id"] == frame_id, where + ": %s frame_id %s" % (t, frame_id))
        pose = grasp["grasp_pose"]["pose"]
        check(all(pose["position"][a] == answer["palm_pose"]["position"].get(a, 0.0) for a in "xyz") and
              all(pose["orientation"][a] == answer["palm_pose"]["orientation"].get(a, 0.0) for a in "xyzw"),
              where + ": grasp_pose is the palm link's pose, to the bit")
        check(grasp["grasp_quality"] == answer["dexterity"], where + ": grasp_quality is DXT")
        check(grasp["max_contact_force"] == 0.0, where + ": max_contact_force 0")
        check(grasp["allowed_touch_objects"] == list(touch), where + ": allowed_touch_objects")


workdir = tempfile.mkdtemp(prefix="graspctl-moveit-")
port_file = os.path.join(workdir, "port")
log = open(os.path.join(workdir, "graspd.stderr"), "w")
server = subprocess.Popen([graspd, "--listen", "127.0.0.1:0", "--port-file", port_file, "--hands-dir", hands_dir],
                          stderr=log)
try:
    deadline = time.monotonic() + 30
    while not os.path.exists(port_file) and time.monotonic() < deadline and server.poll() is None:
        time.sleep(0.01)
    address = "127.0.0.1:%d" % int(open(port_file).read())
    listed = run(["hands"])
    hands = {h["id"]: h for h in json.loads(listed.stdout)["hands"]}
    paper = json.load(open(paper_file))

    # bh3, the paper scenario: one grasp with its pre-grasp, frame "table", two touch objects.
    response, grasps = plan_both("paper", paper, "table", ["--touch-object", "sphere", "--touch-object", "table top"])
    if response is not None:
        check(response["status"] == "PLAN_STATUS_OPTIMAL", "paper: OPTIMAL")
        check_grasps("paper", paper, response, grasps, hands[paper["hand"]["hand_id"]], "table",
                     ["sphere", "table top"])

    # Alternatives: max_grasps 8 with the orientation free, the contacts moved until some appear.
    found = False
    for i in range(12):
        request = copy.deepcopy(paper)
        request["options"].update({"max_grasps": 8, "orientation_mode": "ORIENTATION_MODE_FREE",
                                   "max_orientation_change": 0.6 + 0.1 * i, "num_starts": 32})
        response, grasps = plan_both("alternatives", request)
        if response is not None and response.get("alternatives"):
            found = True
            check_grasps("alternatives", request, response, grasps, hands["bh3"])
            break
    check(found, "a bh3 case with alternatives")

    # Barrett: a request from its own kinematics (mid-range joints, the coupled ones by their rule).
    barrett = hands["barrett"]
    coupled = [j["name"] for j in barrett["joints"] if j.get("source_joint")]
    check(len(coupled) > 0, "barrett has coupled joints (%s)" % ", ".join(coupled))
    position = {}
    for j in barrett["joints"]:
        if not j.get("source_joint"):
            position[j["name"]] = j["lower"] + 0.4 * (j["upper"] - j["lower"])
    for j in barrett["joints"]:
        if j.get("source_joint"):
            position[j["name"]] = j.get("multiplier", 0.0) * position[j["source_joint"]] + j.get("offset", 0.0)
    evaluate = {"hand": {"hand_id": "barrett"}, "joints": [{"name": n, "position": p} for n, p in position.items()]}
    evaluated = run(["evaluate", "-"], json.dumps(evaluate))
    tips = {f["name"]: f["tip_position"] for f in json.loads(evaluated.stdout)["fingers"]}
    request = {"hand": {"hand_id": "barrett"},
               "contacts": [{"finger": f["name"], "position": tips[f["name"]]} for f in barrett["fingers"]],
               "human": {"palm_pose": {"position": {"x": 0.004, "y": -0.003, "z": 0.002},
                                       "orientation": {"w": 1.0}}},
               "options": {"scale": 1.0, "max_grasps": 4}}
    response, grasps = plan_both("barrett", request)
    if response is not None:
        check(response["status"] == "PLAN_STATUS_OPTIMAL", "barrett: OPTIMAL (%s)" % response.get("message"))
        check_grasps("barrett", request, response, grasps, barrett)
        if grasps:
            names = grasps[0]["grasp_posture"]["joint_names"]
            check(not set(coupled) & set(names), "barrett: no coupled joint in the postures")
            check(len(names) == len(barrett["joints"]) - len(coupled), "barrett: every independent joint")

    # An inline description: the manifest's own text (its URDF inline), coupling and all.
    manifest = json.load(open(os.path.join(hands_dir, "barrett_bh8.hand.json")))
    urdf_path = os.path.join(hands_dir, manifest.pop("urdf_file"))
    manifest["urdf"] = open(urdf_path).read()
    manifest["id"] = "barrett-inline"
    inline = copy.deepcopy(request)
    inline["hand"] = {"description": manifest}
    response, grasps = plan_both("inline", inline)
    check(response is not None, "inline: planned")
    if response is not None:
        check(response["status"] in ("PLAN_STATUS_OPTIMAL", "PLAN_STATUS_FEASIBLE") and len(grasps or []) >= 1,
              "inline: planned, at least one grasp (%s, %d)" % (response["status"], len(grasps or [])))
        inline_hand = copy.deepcopy(barrett)
        inline_hand["id"] = "barrett-inline"
        check_grasps("inline", inline, response, grasps, inline_hand)

    # No pre-grasp: pre_grasp_posture without a point, no approach distance.
    none = copy.deepcopy(paper)
    none["options"]["pre_grasp_distance"] = 0.0
    response, grasps = plan_both("no-pre-grasp", none)
    check(response is not None, "no-pre-grasp: planned")
    if response is not None:
        check(response["status"] in ("PLAN_STATUS_OPTIMAL", "PLAN_STATUS_FEASIBLE") and len(grasps or []) >= 1,
              "no-pre-grasp: planned, at least one grasp (%s, %d)" % (response["status"], len(grasps or [])))
        check("pre_grasp" not in response, "no-pre-grasp: the response has none")
        check_grasps("no-pre-grasp", none, response, grasps, hands["bh3"])

    # UNREACHABLE: an empty list, exit code 4 like the JSON format.
    far = copy.deepcopy(paper)
    far["contacts"][0]["position"]["z"] = 1.0
    far["options"].update({"solver": "SOLVER_INTERIOR_POINT", "num_starts": 2})  # a short search
    response, grasps = plan_both("unreachable", far)
    if response is not None:
        check(response["status"] == "PLAN_STATUS_UNREACHABLE", "unreachable: UNREACHABLE")
        check(grasps == [], "unreachable: an empty list of grasps")

    # Bad command lines: exit 2 with the option named.
    bad = run(["plan", "--format", "ros", paper_file])
    check(bad.returncode == 2 and "--format" in bad.stderr, "--format ros is rejected (%s)" % bad.stderr.strip())
    bad = run(["plan", "--format", "moveit", "--posture-time", "-1", paper_file])
    check(bad.returncode == 2 and "--posture-time" in bad.stderr, "--posture-time -1 is rejected")
    check(server.poll() is None, "graspd still runs")
finally:
    server.terminate()
    server.wait(timeout=30)

print("%d failure(s)" % len(failures))
sys.exit(1 if failures else 0)
