"""The built-in BH-3 ("bh3") in plain Python, from its documented geometry alone (server/README;
the C++ tests' twin is tests/support/urdf_reference.cc's Bh3Urdf, checked against the core by
hands_tests): the Python tests check graspd's answers with it instead of with what graspd says
about them (the fingers' residuals, the joints' limits, the DXT).

Finger roots at azimuths 90° (thumb), 240° (index), 300° (middle) on a 30 mm circle in the palm's
x-z plane; the root frame K has x radial, y the palm's y, z = x × y (a turn of the palm frame
about y by −azimuth). Each finger: a lateral joint about K's x (±20°), then two flexion joints
about z (±80°), the second 56 mm along y, the fingertip 45 mm further along the distal link's y.
"""
import math

AZIMUTH_DEG = {"thumb": 90.0, "index": 240.0, "middle": 300.0}
LIMITS = {}
for _f in AZIMUTH_DEG:
    LIMITS[_f + "_lateral"] = (-math.radians(20.0), math.radians(20.0))
    LIMITS[_f + "_flex1"] = (-math.radians(80.0), math.radians(80.0))
    LIMITS[_f + "_flex2"] = (-math.radians(80.0), math.radians(80.0))
PROXIMAL, DISTAL, ROOT_RADIUS = 0.056, 0.045, 0.030


def _mul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def _apply(r, v):
    return [sum(r[i][k] * v[k] for k in range(3)) for i in range(3)]


def _rx(t):
    c, s = math.cos(t), math.sin(t)
    return [[1, 0, 0], [0, c, -s], [0, s, c]]


def _ry(t):
    c, s = math.cos(t), math.sin(t)
    return [[c, 0, s], [0, 1, 0], [-s, 0, c]]


def _rz(t):
    c, s = math.cos(t), math.sin(t)
    return [[c, -s, 0], [s, c, 0], [0, 0, 1]]


def _quaternion_matrix(x, y, z, w):
    n = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    return [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]


def fingertip(palm_position, palm_orientation, joints, finger):
    """The fingertip of `finger` in world: palm_position (x, y, z), palm_orientation a quaternion
    (x, y, z, w), joints a dict name -> angle (rad)."""
    a = math.radians(AZIMUTH_DEG[finger])
    root = [ROOT_RADIUS * math.cos(a), 0.0, ROOT_RADIUS * math.sin(a)]
    r1 = _mul(_mul(_ry(-a), _rx(joints[finger + "_lateral"])), _rz(joints[finger + "_flex1"]))
    knuckle = [root[i] + _apply(r1, [0.0, PROXIMAL, 0.0])[i] for i in range(3)]
    r2 = _mul(r1, _rz(joints[finger + "_flex2"]))
    tip = [knuckle[i] + _apply(r2, [0.0, DISTAL, 0.0])[i] for i in range(3)]
    world = _apply(_quaternion_matrix(*palm_orientation), tip)
    return [world[i] + palm_position[i] for i in range(3)]


def dexterity(joints):
    """DXT (Li, Zhang and Guo, Def. 1 and 2): min over the nine joints of 1 − |θ − mid| / half-range."""
    return min(1.0 - abs(joints[n] - 0.5 * (lo + hi)) / (0.5 * (hi - lo)) for n, (lo, hi) in LIMITS.items())


def limit_violation(joints):
    """The largest amount by which a joint lies outside its limits (0 within)."""
    return max(max(lo - joints[n], joints[n] - hi, 0.0) for n, (lo, hi) in LIMITS.items())


def check_answer(request, answer):
    """Problems of a PlanGraspResponse for `request` on bh3 by this reference (empty: none): every
    joint once, within its limits, every contact within 1e-6 m of its fingertip, the DXT as stated."""
    problems = []
    joints = {}
    for j in answer.joints:
        if j.name in joints or j.name not in LIMITS:
            problems.append("joint %r unknown or twice" % j.name)
        joints[j.name] = j.position
    if set(joints) != set(LIMITS):
        return problems + ["joints %s, expected %s" % (sorted(joints), sorted(LIMITS))]
    if limit_violation(joints) > 1e-9:
        problems.append("a joint outside its limits by %g" % limit_violation(joints))
    p, o = answer.palm_pose.position, answer.palm_pose.orientation
    for c in request.contacts:
        tip = fingertip((p.x, p.y, p.z), (o.x, o.y, o.z, o.w), joints, c.finger)
        off = math.dist(tip, (c.position.x, c.position.y, c.position.z))
        if off > 1e-6:
            problems.append("%s's fingertip %.3g m from its contact" % (c.finger, off))
    if abs(dexterity(joints) - answer.dexterity) > 1e-9:
        problems.append("DXT %r stated, %r from the joints" % (answer.dexterity, dexterity(joints)))
    return problems
