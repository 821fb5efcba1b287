#include "render.h"

#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <limits>
#include <sstream>
#include <stdexcept>

#include "conversions.h"
#include "grasp/collision.h"
#include "grasp/kinematics.h"
#include "grasp/object.h"
#include "grasp/validate.h"
#include "hand_registry.h"
#include "validation.h"

extern char** environ;

namespace grasp::client {
namespace {

namespace fs = std::filesystem;
using Eigen::Vector2d;
using Eigen::Vector3d;

// ---- Scene ----

HandPosture Posture(const HandModel& model, const Eigen::Isometry3d& X_WL,
                    const google::protobuf::RepeatedPtrField<v1::JointState>& joints) {
  Eigen::VectorXd theta = Eigen::VectorXd::Zero(model.num_joints());
  for (const v1::JointState& j : joints) theta[model.FindJoint(j.name())] = j.position();
  HandPosture posture;
  posture.X_WF = X_WL * model.X_LF();
  FingerKinematics fk(model);
  for (int f = 0; f < static_cast<int>(model.fingers().size()); ++f) {
    const Finger& finger = model.fingers()[f];
    ComputeFingerKinematics(model, f, theta, fk);
    HandPosture::FingerPose pose;
    pose.name = finger.name;
    for (int c = 0; c < fk.size; ++c) {
      pose.joint_names.push_back(model.joints()[finger.chain[c]].name);
      pose.joints.push_back(X_WL * Vector3d(fk.p_LO.col(c)));
    }
    pose.tip = X_WL * fk.p_LT;
    posture.fingers.push_back(std::move(pose));
  }
  return posture;
}

// ---- Views and projection ----

struct View {
  const char* id;
  const char* label;
  Vector3d right, up, toward;  // screen right, screen up, towards the viewer (right-handed)
};

std::array<View, 4> Views() {
  constexpr double kPi = 3.14159265358979323846;
  const double az = 35.0 * kPi / 180.0, el = 25.0 * kPi / 180.0;
  const Vector3d right(std::cos(az), std::sin(az), 0.0);
  const Vector3d toward(std::sin(az) * std::cos(el), -std::cos(az) * std::cos(el), std::sin(el));
  return {{{"view-front", "Front (x right, z up)", Vector3d::UnitX(), Vector3d::UnitZ(), -Vector3d::UnitY()},
           {"view-side", "Side (y right, z up)", Vector3d::UnitY(), Vector3d::UnitZ(), Vector3d::UnitX()},
           {"view-top", "Top (x right, y up)", Vector3d::UnitX(), Vector3d::UnitY(), Vector3d::UnitZ()},
           {"view-oblique", "Oblique (azimuth 35\u00b0, elevation 25\u00b0)", right, toward.cross(right),
            toward}}};
}

// Layout (px): a title band, four panels in a 2 × 2 grid, a legend band.
constexpr int kMargin = 16, kTitle = 58, kPanelW = 480, kPanelH = 380, kLegend = 66;
constexpr int kInsetTop = 30, kInsetBottom = 36, kInsetSide = 22;
constexpr int kWidth = 3 * kMargin + 2 * kPanelW;
constexpr int kHeight = kTitle + 2 * kPanelH + 2 * kMargin + kLegend;

// Finger colours (none red, green or blue: those are the palm frame's axes).
constexpr std::array<const char*, 6> kFingerColours = {"#7b3294", "#e66101", "#8c510a",
                                                       "#c51b7d", "#01665e", "#4d4d4d"};

std::string Num(double v) {
  char buffer[32];
  std::snprintf(buffer, sizeof buffer, "%.4f", v);
  return buffer;
}

std::string Escape(const std::string& text) {
  std::string out;
  for (char c : text) {
    switch (c) {
      case '&':
        out += "&amp;";
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '"':
        out += "&quot;";
        break;
      case '\'':
        out += "&apos;";
        break;
      default:
        out += c;
    }
  }
  return out;
}

// Every point the scene draws, for the bounds of each view.
std::vector<Vector3d> ScenePoints(const RenderScene& s) {
  std::vector<Vector3d> points;
  for (const HandPosture* p : {&s.optimum, &s.initial}) {
    points.push_back(p->X_WF.translation());
    for (int a = 0; a < 3; ++a) points.push_back(p->X_WF * (s.axis_length * Vector3d::Unit(a)));
    for (const auto& f : p->fingers) {
      points.insert(points.end(), f.joints.begin(), f.joints.end());
      points.push_back(f.tip);
    }
  }
  for (const auto& c : s.contacts) points.push_back(c.second);
  for (const RenderScene::Box& box : s.boxes) {
    for (int i = 0; i < 8; ++i) {
      const Vector3d corner((i & 1 ? 0.5 : -0.5) * box.size.x(), (i & 2 ? 0.5 : -0.5) * box.size.y(),
                            (i & 4 ? 0.5 : -0.5) * box.size.z());
      points.push_back(box.pose * corner);
    }
  }
  return points;
}

struct Bounds {
  Vector2d lo = Vector2d::Constant(std::numeric_limits<double>::infinity());
  Vector2d hi = -Vector2d::Constant(std::numeric_limits<double>::infinity());
  void Add(const Vector2d& p, double pad = 0.0) {
    lo = lo.cwiseMin(p - Vector2d::Constant(pad));
    hi = hi.cwiseMax(p + Vector2d::Constant(pad));
  }
};

// A view placed in its panel: world point → panel pixel, and depth (larger = nearer the viewer).
struct Projection {
  View view;
  Vector2d centre_m;   // the scene's centre in view coordinates (m)
  Vector2d centre_px;  // where it lands in the panel (px)
  double scale;        // px per m
  [[nodiscard]] Vector2d Px(const Vector3d& p) const {
    const Vector2d v(view.right.dot(p), view.up.dot(p));
    return {centre_px.x() + scale * (v.x() - centre_m.x()), centre_px.y() - scale * (v.y() - centre_m.y())};
  }
  [[nodiscard]] double Depth(const Vector3d& p) const { return view.toward.dot(p); }
};

// Drawn elements of one view, painted far to near.
struct Item {
  double depth;
  int sequence;
  std::string svg;
};

class ViewPainter {
 public:
  explicit ViewPainter(const Projection& projection) : p_(projection) {}
  void Add(double depth, std::string svg) {
    items_.push_back({depth, static_cast<int>(items_.size()), std::move(svg)});
  }
  std::string Paint() {
    std::stable_sort(items_.begin(), items_.end(),
                     [](const Item& a, const Item& b) { return a.depth < b.depth; });
    std::string out;
    for (const Item& i : items_) out += "    " + i.svg + "\n";
    return out;
  }
  const Projection& projection() const { return p_; }

 private:
  Projection p_;
  std::vector<Item> items_;
};

std::string Points(const Projection& p, const std::vector<Vector3d>& points) {
  std::string out;
  for (const Vector3d& q : points) {
    const Vector2d px = p.Px(q);
    out += (out.empty() ? "" : " ") + Num(px.x()) + "," + Num(px.y());
  }
  return out;
}

double MeanDepth(const Projection& p, const std::vector<Vector3d>& points) {
  double sum = 0.0;
  for (const Vector3d& q : points) sum += p.Depth(q);
  return points.empty() ? 0.0 : sum / static_cast<double>(points.size());
}

// Convex hull of 2-D points (Andrew's monotone chain), counter-clockwise.
std::vector<Vector2d> Hull(std::vector<Vector2d> points) {
  std::sort(points.begin(), points.end(), [](const Vector2d& a, const Vector2d& b) {
    return a.x() < b.x() || (a.x() == b.x() && a.y() < b.y());
  });
  if (points.size() < 3) return points;
  auto cross = [](const Vector2d& o, const Vector2d& a, const Vector2d& b) {
    return (a - o).x() * (b - o).y() - (a - o).y() * (b - o).x();
  };
  std::vector<Vector2d> hull(2 * points.size());
  size_t k = 0;
  for (size_t i = 0; i < points.size(); ++i) {
    while (k >= 2 && cross(hull[k - 2], hull[k - 1], points[i]) <= 0) --k;
    hull[k++] = points[i];
  }
  for (size_t i = points.size() - 1, t = k + 1; i > 0; --i) {
    while (k >= t && cross(hull[k - 2], hull[k - 1], points[i - 1]) <= 0) --k;
    hull[k++] = points[i - 1];
  }
  hull.resize(k - 1);
  return hull;
}

void PaintPosture(ViewPainter& painter, const RenderScene& s, const HandPosture& posture, const char* which) {
  const Projection& p = painter.projection();
  const std::string cls = std::string(" ") + which;
  const bool initial = std::string(which) == "initial";
  // The palm: the hull of the palm frame origin and the finger roots.
  std::vector<Vector3d> palm = {posture.X_WF.translation()};
  for (const auto& f : posture.fingers)
    if (!f.joints.empty()) palm.push_back(f.joints.front());
  std::vector<Vector2d> palm_px;
  for (const Vector3d& q : palm) palm_px.push_back(p.Px(q));
  std::string hull;
  for (const Vector2d& q : Hull(palm_px)) hull += (hull.empty() ? "" : " ") + Num(q.x()) + "," + Num(q.y());
  painter.Add(MeanDepth(p, palm), "<polygon class=\"palm" + cls + "\" points=\"" + hull + "\"/>");
  // Palm frame axes.
  const Vector3d o = posture.X_WF.translation();
  const Vector2d o_px = p.Px(o);
  for (int a = 0; a < 3; ++a) {
    const Vector3d end = posture.X_WF * (s.axis_length * Vector3d::Unit(a));
    const Vector2d e = p.Px(end);
    const char* name = a == 0 ? "x" : a == 1 ? "y" : "z";
    painter.Add(0.5 * (p.Depth(o) + p.Depth(end)),
                "<line class=\"axis axis-" + std::string(name) + cls + "\" x1=\"" + Num(o_px.x()) +
                    "\" y1=\"" + Num(o_px.y()) + "\" x2=\"" + Num(e.x()) + "\" y2=\"" + Num(e.y()) + "\"/>");
  }
  for (size_t f = 0; f < posture.fingers.size(); ++f) {
    const auto& finger = posture.fingers[f];
    const std::string colour = kFingerColours[f % kFingerColours.size()];
    const std::string data = " data-finger=\"" + Escape(finger.name) + "\"";
    std::vector<Vector3d> chain = finger.joints;
    chain.push_back(finger.tip);
    painter.Add(MeanDepth(p, chain), "<polyline class=\"link" + cls + "\"" + data + " stroke=\"" + colour +
                                         "\" points=\"" + Points(p, chain) + "\"/>");
    for (size_t j = 0; j < finger.joints.size(); ++j) {
      const Vector2d c = p.Px(finger.joints[j]);
      painter.Add(p.Depth(finger.joints[j]) + 1e-7,
                  "<circle class=\"joint" + cls + "\"" + data + " data-joint=\"" +
                      Escape(finger.joint_names[j]) + "\" cx=\"" + Num(c.x()) + "\" cy=\"" + Num(c.y()) +
                      "\" r=\"" + (initial ? "3" : "4") + "\" stroke=\"" + colour + "\"/>");
    }
    const Vector2d t = p.Px(finger.tip);
    painter.Add(p.Depth(finger.tip) + 1e-7, "<circle class=\"fingertip" + cls + "\"" + data + " cx=\"" +
                                                Num(t.x()) + "\" cy=\"" + Num(t.y()) +
                                                "\" r=\"4.5\" fill=\"" + colour + "\"/>");
  }
  if (initial) return;
  for (const RenderScene::LinkCapsule& c : s.link_capsules) {
    const Vector2d a = p.Px(c.a), b = p.Px(c.b);
    const std::string colour = kFingerColours[c.finger_index % kFingerColours.size()];
    const std::string data = " data-finger=\"" + Escape(c.finger) + "\"";
    painter.Add(0.5 * (p.Depth(c.a) + p.Depth(c.b)) - 1e-7,
                "<line class=\"link-capsule\"" + data + " x1=\"" + Num(a.x()) + "\" y1=\"" + Num(a.y()) +
                    "\" x2=\"" + Num(b.x()) + "\" y2=\"" + Num(b.y()) + "\" stroke=\"" + colour +
                    "\" stroke-width=\"" + Num(2.0 * c.radius * p.scale) + "\"/>");
    if (c.clearance < -kClearanceTolerance) {
      const Vector2d d = p.Px(c.deepest);
      painter.Add(p.Depth(c.deepest) + 1e-5, "<circle class=\"penetration\"" + data + " data-depth=\"" +
                                                 Num(-c.clearance) + "\" cx=\"" + Num(d.x()) + "\" cy=\"" +
                                                 Num(d.y()) + "\" r=\"6\"/>");
    }
  }
}

void PaintObject(ViewPainter& painter, const RenderScene& s) {
  const Projection& p = painter.projection();
  for (const RenderScene::Sphere& sphere : s.spheres) {
    const Vector2d c = p.Px(sphere.center);
    // Orthographic views of a sphere are circles, the oblique one too.
    std::string equator;
    for (int i = 0; i <= 72; ++i) {
      const double a = 2.0 * 3.14159265358979323846 * i / 72.0;
      const Vector2d q = p.Px(sphere.center + sphere.radius * Vector3d(std::cos(a), std::sin(a), 0.0));
      equator += (equator.empty() ? "" : " ") + Num(q.x()) + "," + Num(q.y());
    }
    painter.Add(p.Depth(sphere.center),
                "<g><circle class=\"object sphere\" cx=\"" + Num(c.x()) + "\" cy=\"" + Num(c.y()) +
                    "\" r=\"" + Num(p.scale * sphere.radius) +
                    "\"/><polyline class=\"object-detail\" points=\"" + equator + "\"/></g>");
  }
  for (const RenderScene::Capsule& capsule : s.capsules) {
    const Vector2d a = p.Px(capsule.a), b = p.Px(capsule.b);
    painter.Add(0.5 * (p.Depth(capsule.a) + p.Depth(capsule.b)),
                "<line class=\"object capsule\" x1=\"" + Num(a.x()) + "\" y1=\"" + Num(a.y()) + "\" x2=\"" +
                    Num(b.x()) + "\" y2=\"" + Num(b.y()) + "\" style=\"stroke-width:" +
                    Num(2.0 * capsule.radius * p.scale) + "px\"/>");
  }
  for (const RenderScene::Box& box : s.boxes) {
    std::array<Vector3d, 8> corner;
    for (int i = 0; i < 8; ++i)
      corner[i] = box.pose * Vector3d((i & 1 ? 0.5 : -0.5) * box.size.x(), (i & 2 ? 0.5 : -0.5) * box.size.y(),
                                      (i & 4 ? 0.5 : -0.5) * box.size.z());
    for (int i = 0; i < 8; ++i) {
      for (int bit : {1, 2, 4}) {
        if (i & bit) continue;
        const Vector2d a = p.Px(corner[i]), b = p.Px(corner[i | bit]);
        painter.Add(0.5 * (p.Depth(corner[i]) + p.Depth(corner[i | bit])),
                    "<line class=\"object box-edge\" x1=\"" + Num(a.x()) + "\" y1=\"" + Num(a.y()) +
                        "\" x2=\"" + Num(b.x()) + "\" y2=\"" + Num(b.y()) + "\"/>");
      }
    }
  }
}

void PaintContacts(ViewPainter& painter, const RenderScene& s) {
  const Projection& p = painter.projection();
  for (const auto& [finger, position] : s.contacts) {
    const Vector2d c = p.Px(position);
    // Above the fingertip it should coincide with.
    painter.Add(p.Depth(position) + 1e-6, "<g class=\"contact\" data-finger=\"" + Escape(finger) +
                                              "\" transform=\"translate(" + Num(c.x()) + " " + Num(c.y()) +
                                              ")\"><path d=\"M-6,-6 L6,6 M-6,6 L6,-6\"/></g>");
  }
}

// A length from 1, 2, 5 × 10^k m near `target` m.
double NiceLength(double target) {
  const double decade = std::pow(10.0, std::floor(std::log10(target)));
  double best = decade;
  for (double m : {1.0, 2.0, 5.0, 10.0})
    if (std::abs(m * decade - target) < std::abs(best - target)) best = m * decade;
  return best;
}

std::string LengthLabel(double metres) {
  char buffer[32];
  if (metres < 1.0)
    std::snprintf(buffer, sizeof buffer, "%g mm", metres * 1e3);
  else
    std::snprintf(buffer, sizeof buffer, "%g m", metres);
  return buffer;
}

std::string Decorations(const Projection& p, double bar_m) {
  std::ostringstream out;
  // Which world axes the view shows (short arrows in the lower left corner).
  const Vector2d origin(kInsetSide + 14.0, kPanelH - 20.0);
  out << "    <g class=\"world-axes\">\n";
  for (int a = 0; a < 3; ++a) {
    const Vector2d d(p.view.right[a], -p.view.up[a]);
    if (d.norm() < 0.2) continue;  // (nearly) along the line of sight
    const Vector2d e = origin + 20.0 * d;
    const Vector2d label = origin + 28.0 * d;
    out << "      <line x1=\"" << Num(origin.x()) << "\" y1=\"" << Num(origin.y()) << "\" x2=\"" << Num(e.x())
        << "\" y2=\"" << Num(e.y()) << "\"/><text x=\"" << Num(label.x()) << "\" y=\"" << Num(label.y() + 4.0)
        << "\">"
        << (a == 0   ? "x"
            : a == 1 ? "y"
                     : "z")
        << "</text>\n";
  }
  out << "    </g>\n";
  const double length = bar_m * p.scale;
  const double x1 = kPanelW - kInsetSide, x0 = x1 - length, y = kPanelH - 16.0;
  out << "    <g class=\"scale-bar\"><path d=\"M" << Num(x0) << "," << Num(y - 5) << " V" << Num(y) << " H"
      << Num(x1) << " V" << Num(y - 5) << "\"/><text x=\"" << Num(0.5 * (x0 + x1)) << "\" y=\"" << Num(y - 8)
      << "\" text-anchor=\"middle\">" << LengthLabel(bar_m) << "</text></g>\n";
  return out.str();
}

std::string Legend(const RenderScene& s) {
  std::ostringstream out;
  const int top = kTitle + 2 * kPanelH + 2 * kMargin;
  out << "  <g id=\"legend\" transform=\"translate(" << kMargin << " " << top << ")\">\n";
  int x = 0;
  auto entry = [&](const std::string& glyph, const std::string& text, int width) {
    out << "    <g transform=\"translate(" << x << " 14)\">" << glyph << "<text x=\"30\" y=\"4\">" << text
        << "</text></g>\n";
    x += width;
  };
  entry("<line class=\"legend-link\" x1=\"0\" y1=\"0\" x2=\"24\" y2=\"0\" stroke=\"#4d4d4d\"/>", "optimum",
        104);
  entry("<line class=\"legend-link initial\" x1=\"0\" y1=\"0\" x2=\"24\" y2=\"0\" stroke=\"#4d4d4d\"/>",
        "initial (the mapping's start)", 214);
  entry("<circle class=\"legend-joint\" cx=\"12\" cy=\"0\" r=\"4\" stroke=\"#4d4d4d\"/>", "joint", 84);
  entry("<circle cx=\"12\" cy=\"0\" r=\"4.5\" fill=\"#4d4d4d\"/>", "fingertip", 110);
  entry("<path class=\"legend-contact\" d=\"M6,-6 L18,6 M6,6 L18,-6\"/>", "contact", 100);
  entry(
      "<g class=\"legend-axes\"><line class=\"legend-axis-x\" x1=\"0\" y1=\"0\" x2=\"8\" y2=\"0\"/>"
      "<line class=\"legend-axis-y\" x1=\"8\" y1=\"0\" x2=\"16\" y2=\"0\"/>"
      "<line class=\"legend-axis-z\" x1=\"16\" y1=\"0\" x2=\"24\" y2=\"0\"/></g>",
      "palm frame x, y, z", 160);
  if (s.has_object())
    entry("<rect class=\"legend-object\" x=\"4\" y=\"-7\" width=\"16\" height=\"14\"/>", "object", 90);
  x = 0;
  out << "  </g>\n  <g id=\"legend-fingers\" transform=\"translate(" << kMargin << " " << top + 40
      << ")\">\n";
  for (size_t f = 0; f < s.optimum.fingers.size(); ++f) {
    entry("<line x1=\"0\" y1=\"0\" x2=\"24\" y2=\"0\" stroke-width=\"3\" stroke=\"" +
              std::string(kFingerColours[f % kFingerColours.size()]) + "\"/>",
          Escape(s.optimum.fingers[f].name),
          24 + 14 + 8 * static_cast<int>(s.optimum.fingers[f].name.size()) + 24);
  }
  out << "  </g>\n";
  return out.str();
}

constexpr const char* kStyle = R"(
    text { font-family: 'DejaVu Sans', Arial, Helvetica, sans-serif; font-size: 13px; fill: #222; }
    #title { font-size: 17px; font-weight: bold; }
    #subtitle { font-size: 13px; fill: #444; }
    .panel { fill: #fcfcfc; stroke: #999; stroke-width: 1; }
    .view-label { font-size: 14px; font-weight: bold; }
    .link, .legend-link { fill: none; stroke-width: 3.5; stroke-linejoin: round; stroke-linecap: round; }
    .joint, .legend-joint { fill: #fff; stroke-width: 1.6; }
    .fingertip { stroke: #fff; stroke-width: 1; }
    .palm { fill: #d9d9d9; stroke: #737373; stroke-width: 1.2; fill-opacity: 0.6; }
    .initial { opacity: 0.32; }
    .link.initial, .legend-link.initial { stroke-dasharray: 7 4; }
    .axis, .legend-axes line { stroke-width: 2.5; stroke-linecap: round; }
    .axis-x, .legend-axis-x { stroke: #d62728; }
    .axis-y, .legend-axis-y { stroke: #2ca02c; }
    .axis-z, .legend-axis-z { stroke: #1f77b4; }
    .contact path, .legend-contact { stroke: #000; stroke-width: 2; }
    .object, .legend-object { fill: #9ecae1; fill-opacity: 0.3; stroke: #4292c6; stroke-width: 1.2; }
    .object.box-edge { fill: none; stroke-width: 1.5; }
    .object.capsule { fill: none; stroke-opacity: 0.3; stroke-linecap: round; }
    .link-capsule { stroke-opacity: 0.22; stroke-linecap: round; }
    .penetration { fill: none; stroke: #e31a1c; stroke-width: 2.5; }
    .object-detail { fill: none; stroke: #4292c6; stroke-width: 0.8; stroke-dasharray: 3 3; }
    .world-axes line { stroke: #666; stroke-width: 1.2; }
    .world-axes text { font-size: 11px; fill: #666; text-anchor: middle; }
    .scale-bar path { fill: none; stroke: #222; stroke-width: 1.5; }
    .label { font-size: 11px; fill: #333; }
)";

}  // namespace

namespace {

// The built-in hands and, with a directory, its manifests' (as graspd --hands-dir).
bool LoadHands(const std::string& hands_dir, wire::HandRegistry* registry, std::string* error) {
  if (hands_dir.empty()) return true;
  try {
    registry->LoadDirectory(hands_dir, wire::RequestLimits{}.max_urdf_bytes);
  } catch (const std::exception& e) {
    *error = std::string("--hands-dir: ") + e.what();
    return false;
  }
  return true;
}

}  // namespace

bool FindHandOfResponse(const v1::PlanGraspResponse& response, const std::string& hands_dir, HandModelPtr* model,
                        std::string* error) {
  wire::HandRegistry registry(0);
  if (!LoadHands(hands_dir, &registry, error)) return false;
  std::vector<std::string> matches;
  for (const wire::HandRegistry::Entry& e : registry.List()) {
    // The response names its hand (graspd fills hand_id); answers without one match by joints alone.
    if (!response.hand_id().empty() && e.model->id() != response.hand_id()) continue;
    bool same = e.model->num_joints() == response.joints_size();
    for (int i = 0; same && i < response.joints_size(); ++i) same = e.model->FindJoint(response.joints(i).name()) >= 0;
    if (!same) continue;
    matches.push_back(e.model->id());
    *model = e.model;
  }
  if (matches.size() == 1) return true;
  std::string ids;
  for (const std::string& id : matches) ids += (ids.empty() ? "" : ", ") + id;
  *error = matches.empty() ? "joints: no known hand has exactly these joints; give --request (or --hands-dir)"
                           : "joints: the hands " + ids + " all have these joints; give --request";
  return false;
}

bool ResolveHand(const v1::PlanGraspRequest& request, const std::string& hands_dir, HandModelPtr* model,
                 std::string* error) {
  const wire::RequestLimits limits;
  const grpc::Status valid = wire::ValidatePlanRequest(request, limits);
  if (!valid.ok()) {
    *error = valid.error_message();
    return false;
  }
  wire::HandRegistry registry(0);
  if (!LoadHands(hands_dir, &registry, error)) return false;
  grpc::Status resolved;
  try {
    resolved = registry.Resolve(request.hand(), model);
  } catch (const FieldError& e) {  // a description the loader rejects
    *error = e.what();
    return false;
  }
  if (!resolved.ok()) {
    *error = resolved.error_message();
    if (resolved.error_code() == grpc::StatusCode::NOT_FOUND && hands_dir.empty())
      *error += "; --hands-dir DIR reads the manifests of a hands directory";
    return false;
  }
  // The plan's own rules, as graspd applies them (grasp/validate.h); the warm start's joint names
  // first, which the conversion maps onto the hand.
  if (request.options().has_warm_start()) {
    const grpc::Status joints =
        wire::ValidateJointStates(request.options().warm_start().joints(), **model, "options.warm_start.joints");
    if (!joints.ok()) {
      *error = joints.error_message();
      return false;
    }
  }
  try {
    ValidateRequest(**model, wire::FromProto(request, **model));
  } catch (const FieldError& e) {
    *error = e.what();
    return false;
  }
  return true;
}

// The answer's poses and joint lists, checked as graspd checks a request's (proto/validation.h).
bool ValidAnswer(const v1::PlanGraspResponse& response, const HandModel& model, std::string* error) {
  if (!response.has_palm_pose()) {
    *error = "palm_pose: missing";
    return false;
  }
  grpc::Status s;
  for (const auto& [pose, path] :
       {std::pair{&response.palm_pose(), "palm_pose"}, std::pair{&response.initial_palm_pose(), "initial_palm_pose"}})
    if (s.ok()) s = wire::ValidatePose(*pose, path);
  for (const auto& [joints, path] :
       {std::pair{&response.joints(), "joints"}, std::pair{&response.initial_joints(), "initial_joints"}})
    if (s.ok()) s = wire::ValidateJointStates(*joints, model, path);
  if (!s.ok()) *error = s.error_message();
  return s.ok();
}

bool BuildScene(const v1::PlanGraspRequest& request, const v1::PlanGraspResponse& response,
                const HandModel& model, RenderScene* scene, std::string* error) {
  if (!ValidAnswer(response, model, error)) return false;
  RenderScene& s = *scene;
  s.hand_id = model.id();
  s.status = v1::PlanStatus_Name(response.status());
  s.dexterity = response.dexterity();
  s.initial_dexterity = response.initial_dexterity();
  s.orientation_change = response.orientation_change();
  s.optimum = Posture(model, wire::FromProto(response.palm_pose()), response.joints());
  s.initial = Posture(model, wire::FromProto(response.initial_palm_pose()), response.initial_joints());
  // The response's fingertips must be where its joints put this hand's: else it is another hand's.
  for (int i = 0; i < response.fingers_size(); ++i) {
    const v1::FingerResult& f = response.fingers(i);
    const int index = model.FindFinger(f.name());
    const std::string path = "fingers[" + std::to_string(i) + "]";
    if (index < 0) {
      *error = path + ".name: unknown finger '" + f.name() + "' of hand '" + model.id() + "'";
      return false;
    }
    const double distance = (wire::FromProto(f.tip_position()) - s.optimum.fingers[index].tip).norm();
    if (!(distance <= 1e-6)) {
      std::ostringstream m;
      m << path << ".tip_position: " << distance
        << " m from where the joints and palm_pose put the fingertip of '" << f.name() << "' of hand '"
        << model.id() << "' (is the response of this request?)";
      *error = m.str();
      return false;
    }
  }
  for (const v1::Contact& c : request.contacts())
    s.contacts.emplace_back(c.finger(), wire::FromProto(c.position()));
  const GraspObject object = wire::FromProto(request.object());
  for (const ObjectShape& shape : object.shapes) {
    switch (shape.kind) {
      case ObjectShape::Kind::kSphere:
        s.spheres.push_back({shape.a, shape.radius});
        break;
      case ObjectShape::Kind::kBox:
        s.boxes.push_back({shape.X_WB, 2.0 * shape.half_size});
        break;
      case ObjectShape::Kind::kCapsule:
        s.capsules.push_back({shape.a, shape.b, shape.radius});
        break;
    }
  }
  if (!object.empty()) {
    Eigen::VectorXd theta = Eigen::VectorXd::Zero(model.num_joints());
    for (const v1::JointState& j : response.joints()) theta[model.FindJoint(j.name())] = j.position();
    std::vector<bool> contacting(model.fingers().size(), false);
    for (const v1::Contact& c : request.contacts()) contacting[model.FindFinger(c.finger())] = true;
    for (const WorldCapsule& w :
         WorldCapsules(model, wire::FromProto(response.palm_pose()), theta, object, contacting)) {
      RenderScene::LinkCapsule c;
      c.finger = model.fingers()[w.finger].name;
      c.finger_index = w.finger;
      c.a = w.a;
      c.b = w.b;
      c.radius = w.radius;
      c.clearance = w.clearance;
      c.deepest = w.nearest;
      s.link_capsules.push_back(c);
    }
  }
  s.axis_length = 0.25 * model.characteristic_length();
  return true;
}

SvgSize PictureSize() { return {kWidth, kHeight}; }

namespace {

// Finger names beside the optimum's fingertips, above everything; one under the other where
// fingertips coincide in the view.
std::string FingerLabels(const Projection& projection, const RenderScene& s) {
  std::ostringstream out;
  std::vector<std::pair<Vector2d, double>> placed;  // anchor, width (px)
  for (const auto& f : s.optimum.fingers) {
    Vector2d at = projection.Px(f.tip) + Vector2d(8.0, -8.0);
    const double width = 7.0 * static_cast<double>(f.name.size());
    for (bool moved = true; moved;) {
      moved = false;
      for (const auto& [other, other_width] : placed) {
        if (at.x() < other.x() + other_width && other.x() < at.x() + width &&
            std::abs(at.y() - other.y()) < 13.0) {
          at.y() = other.y() + 14.0;
          moved = true;
        }
      }
    }
    placed.emplace_back(at, width);
    out << "    <text class=\"label\" x=\"" << Num(at.x()) << "\" y=\"" << Num(at.y()) << "\">"
        << Escape(f.name) << "</text>\n";
  }
  return out.str();
}

}  // namespace

std::string RenderSvg(const RenderScene& s) {
  const std::array<View, 4> views = Views();
  const std::vector<Vector3d> points = ScenePoints(s);
  // One scale for the four views: the largest at which each view's extent fits its panel.
  const double inner_w = kPanelW - 2.0 * kInsetSide, inner_h = kPanelH - kInsetTop - kInsetBottom;
  std::array<Bounds, 4> bounds;
  double scale = std::numeric_limits<double>::infinity();
  for (size_t v = 0; v < views.size(); ++v) {
    for (const Vector3d& q : points) bounds[v].Add({views[v].right.dot(q), views[v].up.dot(q)});
    for (const RenderScene::Sphere& sphere : s.spheres)
      bounds[v].Add({views[v].right.dot(sphere.center), views[v].up.dot(sphere.center)}, sphere.radius);
    for (const RenderScene::Capsule& capsule : s.capsules)
      for (const Vector3d& end : {capsule.a, capsule.b})
        bounds[v].Add({views[v].right.dot(end), views[v].up.dot(end)}, capsule.radius);
    const Vector2d extent = (bounds[v].hi - bounds[v].lo).cwiseMax(Vector2d::Constant(1e-3));
    scale = std::min({scale, inner_w / extent.x(), inner_h / extent.y()});
  }
  scale *= 0.94;  // room for markers and labels at the edges
  const double bar_m = NiceLength(0.2 * inner_w / scale);

  std::ostringstream out;
  out << "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n"
      << "<svg xmlns=\"http://www.w3.org/2000/svg\" version=\"1.1\" width=\"" << kWidth << "\" height=\""
      << kHeight << "\" viewBox=\"0 0 " << kWidth << " " << kHeight << "\" data-hand=\"" << Escape(s.hand_id)
      << "\" data-status=\"" << Escape(s.status) << "\" data-dexterity=\"" << std::setprecision(17)
      << s.dexterity << "\" data-initial-dexterity=\"" << s.initial_dexterity << std::setprecision(6)
      << "\">\n";
  char dxt[96];
  std::snprintf(dxt, sizeof dxt, "DXT %.6g (initial DXT %.6g)", s.dexterity, s.initial_dexterity);
  out << "  <title>Grasp of hand " << Escape(s.hand_id) << ": " << Escape(s.status) << ", " << dxt
      << "</title>\n";
  out << "  <style type=\"text/css\"><![CDATA[" << kStyle << "  ]]></style>\n";
  out << "  <rect x=\"0\" y=\"0\" width=\"" << kWidth << "\" height=\"" << kHeight
      << "\" fill=\"#ffffff\"/>\n";
  out << "  <text id=\"title\" x=\"" << kMargin << "\" y=\"26\">Hand " << Escape(s.hand_id) << " \u2014 "
      << Escape(s.status) << " \u2014 " << dxt << "</text>\n";
  char turned[96] = "";
  if (s.orientation_change > 0.0)
    std::snprintf(turned, sizeof turned, " The palm turned %.3g rad from the human palm (free orientation).",
                  s.orientation_change);
  out << "  <text id=\"subtitle\" x=\"" << kMargin << "\" y=\"46\">The optimum (solid) and the initial "
      << "configuration (faded, dashed); world frame, orthographic, one scale for every view." << turned
      << "</text>\n";

  for (size_t v = 0; v < views.size(); ++v) {
    const int col = static_cast<int>(v % 2), row = static_cast<int>(v / 2);
    const int x0 = kMargin + col * (kPanelW + kMargin), y0 = kTitle + row * (kPanelH + kMargin);
    Projection projection{views[v], 0.5 * (bounds[v].lo + bounds[v].hi),
                          Vector2d(0.5 * kPanelW, kInsetTop + 0.5 * inner_h), scale};
    out << "  <g class=\"view\" id=\"" << views[v].id << "\" transform=\"translate(" << x0 << " " << y0
        << ")\" data-px-per-m=\"" << Num(scale) << "\">\n";
    out << "    <rect class=\"panel\" x=\"0\" y=\"0\" width=\"" << kPanelW << "\" height=\"" << kPanelH
        << "\"/>\n";
    out << "    <text class=\"view-label\" x=\"10\" y=\"20\">" << views[v].label << "</text>\n";
    ViewPainter painter(projection);
    PaintObject(painter, s);
    PaintPosture(painter, s, s.initial, "initial");
    PaintPosture(painter, s, s.optimum, "optimum");
    PaintContacts(painter, s);
    out << painter.Paint();
    out << FingerLabels(projection, s);
    out << Decorations(projection, bar_m);
    out << "  </g>\n";
  }
  out << Legend(s);
  out << "</svg>\n";
  return out.str();
}

namespace {

std::string FindOnPath(const std::string& name) {
  const char* path = std::getenv("PATH");
  std::istringstream dirs(path ? path : "");
  std::string dir;
  while (std::getline(dirs, dir, ':')) {
    if (dir.empty()) continue;
    const std::string candidate = dir + "/" + name;
    if (access(candidate.c_str(), X_OK) == 0) return candidate;
  }
  return "";
}

// Runs argv, its stdout and stderr into `log`; the exit code (128 + signal), -1 if it did not start.
int Run(const std::vector<std::string>& argv, const std::string& log) {
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 0, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_addopen(&actions, 1, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0600);
  posix_spawn_file_actions_adddup2(&actions, 1, 2);
  std::vector<char*> args;
  for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  pid_t pid = -1;
  const int spawned = posix_spawn(&pid, args[0], &actions, nullptr, args.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (spawned != 0) return -1;
  int status = 0;
  while (waitpid(pid, &status, 0) < 0) {
    if (errno != EINTR) return -1;
  }
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

}  // namespace

bool ConvertSvgToPng(const std::string& svg_file, const std::string& png_file, SvgSize size,
                     std::string* error) {
  std::vector<std::string> argv;
  const std::string svg = fs::absolute(svg_file).string(), png = fs::absolute(png_file).string();
  if (const std::string rsvg = FindOnPath("rsvg-convert"); !rsvg.empty()) {
    argv = {rsvg, "--format", "png", "--output", png, svg};
  } else if (const std::string chromium = FindOnPath("chromium"); !chromium.empty()) {
    argv = {chromium,
            "--headless",
            "--disable-gpu",
            "--hide-scrollbars",
            "--screenshot=" + png,
            "--window-size=" + std::to_string(size.width) + "," + std::to_string(size.height)};
    if (geteuid() == 0) argv.push_back("--no-sandbox");  // Chromium refuses to run as root otherwise
    argv.push_back("file://" + svg);
  } else {
    *error =
        "--png needs rsvg-convert (Debian package librsvg2-bin) or chromium on PATH; neither is there "
        "(the SVG is written: " +
        svg_file + ")";
    return false;
  }
  const std::string log = png + ".log";
  const int code = Run(argv, log);
  std::ifstream log_in(log);
  std::ostringstream output;
  output << log_in.rdbuf();
  std::error_code ec;
  fs::remove(log, ec);
  std::ifstream in(png, std::ios::binary);
  char magic[8] = {};
  in.read(magic, sizeof magic);
  if (code != 0 || !in || std::string(magic, 8) != "\x89PNG\r\n\x1a\n") {
    *error = argv[0] + " did not write a PNG to " + png_file + " (exit code " + std::to_string(code) + ")" +
             (output.str().empty() ? "" : ":\n" + output.str());
    return false;
  }
  return true;
}

}  // namespace grasp::client
