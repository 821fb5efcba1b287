#include "grasp/collision.h"

#include <algorithm>

#include "grasp/body_distance.h"

namespace grasp {
namespace {

// Consecutive chain points nearer than this (m) make no capsule.
constexpr double kMinCapsuleLength = 1e-9;

}  // namespace

bool LinkCapsule::distal(const HandModel& model) const {
  return to == static_cast<int>(model.fingers()[finger].chain.size());
}

std::vector<LinkCapsule> LinkCapsules(const HandModel& model) {
  std::vector<LinkCapsule> capsules;
  FingerKinematics fk(model);
  const Eigen::VectorXd zero = Eigen::VectorXd::Zero(model.num_joints());
  for (int f = 0; f < static_cast<int>(model.fingers().size()); ++f) {
    ComputeFingerKinematics(model, f, zero, fk);
    int from = 0;
    for (int to = 1; to <= fk.size; ++to) {
      const double length = (ChainPoint(fk, to) - ChainPoint(fk, from)).norm();
      if (length < kMinCapsuleLength && to < fk.size) continue;  // the same origin: one knuckle
      capsules.push_back({f, from, to, model.fingers()[f].link_radius, length});
      from = to;
    }
  }
  return capsules;
}

double ExemptFraction(const HandModel& model, const LinkCapsule& capsule, bool contacting) {
  if (!contacting || !capsule.distal(model)) return 0.0;
  if (capsule.length <= kTipExemptRadii * capsule.radius) return 1.0;
  return kTipExemptRadii * capsule.radius / capsule.length;
}

CentreLine CheckedCentreLine(const Eigen::Vector3d& a, const Eigen::Vector3d& b, double exempt) {
  return {a, b, a + (1.0 - exempt) * (b - a)};
}

std::vector<CapsuleApproach> CapsuleApproaches(const HandModel& model, const std::vector<LinkCapsule>& capsules,
                                               const Eigen::Isometry3d& X_WL, const Eigen::VectorXd& theta,
                                               const GraspObject& object, const std::vector<bool>& contacting) {
  std::vector<CapsuleApproach> out;
  FingerKinematics fk(model);
  int computed = -1;
  for (const LinkCapsule& c : capsules) {
    if (c.finger != computed) {
      ComputeFingerKinematics(model, c.finger, theta, fk);
      computed = c.finger;
    }
    CapsuleApproach& approach = out.emplace_back();
    approach.exempt = ExemptFraction(model, c, contacting[c.finger]);
    approach.line = CheckedCentreLine(X_WL * ChainPoint(fk, c.from), X_WL * ChainPoint(fk, c.to), approach.exempt);
    approach.nearest = approach.line.a;
    if (approach.exempt >= 1.0) continue;
    const CentreLine& line = approach.line;
    for (size_t s = 0; s < object.shapes.size(); ++s) {
      const SegmentApproach hit = SegmentDistance(object.shapes[s], line.a, line.checked_b);
      if (hit.distance - c.radius < approach.clearance) {
        approach.clearance = hit.distance - c.radius;
        approach.shape = static_cast<int>(s);
        approach.nearest = line.a + hit.s * (line.checked_b - line.a);
      }
    }
  }
  return out;
}

std::vector<WorldCapsule> WorldCapsules(const HandModel& model, const Eigen::Isometry3d& X_WL,
                                        const Eigen::VectorXd& theta, const GraspObject& object,
                                        const std::vector<bool>& contacting) {
  const std::vector<LinkCapsule> capsules = LinkCapsules(model);
  const std::vector<CapsuleApproach> approaches = CapsuleApproaches(model, capsules, X_WL, theta, object, contacting);
  std::vector<WorldCapsule> out;
  for (size_t i = 0; i < capsules.size(); ++i) {
    const CapsuleApproach& approach = approaches[i];
    WorldCapsule w;
    w.finger = capsules[i].finger;
    w.a = approach.line.a;
    w.b = approach.line.b;
    w.checked_b = approach.line.checked_b;
    w.radius = capsules[i].radius;
    w.clearance = approach.clearance;
    w.nearest = approach.nearest;
    out.push_back(w);
  }
  return out;
}

namespace {

// The bodies' part of FingerClearances: each body against each shape, into the entry of every
// finger whose chain holds the body's joint (the palm's, the last, when none does).
void AddBodyClearances(const HandModel& model, const Eigen::Isometry3d& X_WL, const Eigen::VectorXd& theta,
                       const GraspObject& object, const std::vector<bool>& contacting,
                       std::vector<FingerClearance>& out) {
  const auto& fingers = model.fingers();
  std::vector<std::vector<int>> fingers_of_joint(model.joints().size());
  for (int f = 0; f < static_cast<int>(fingers.size()); ++f)
    for (int joint : fingers[f].chain) fingers_of_joint[joint].push_back(f);
  const std::vector<bool> touching = TouchingDistalJoints(model, contacting);
  std::vector<Eigen::Isometry3d> X_LJ;
  JointFrames(model, theta, X_LJ);
  const std::vector<int> palm{static_cast<int>(fingers.size())};
  for (int b = 0; b < static_cast<int>(model.bodies().size()); ++b) {
    const CollisionBody& body = model.bodies()[b];
    if (body.joint >= 0 && touching[body.joint]) continue;
    const PlacedBody placed = PlaceBody(body, BodyPose(X_WL, X_LJ, body));
    const std::vector<int>& entries =
        body.joint >= 0 && !fingers_of_joint[body.joint].empty() ? fingers_of_joint[body.joint] : palm;
    for (int s = 0; s < static_cast<int>(object.shapes.size()); ++s) {
      const BodyApproach hit = BodyDistance(placed, object.shapes[s]);
      for (int f : entries) {
        FingerClearance& entry = out[f];
        if (hit.distance < entry.clearance) entry = {hit.distance, -1, b, s, hit.p_body};
      }
    }
  }
}

}  // namespace

std::vector<bool> TouchingDistalJoints(const HandModel& model, const std::vector<bool>& contacting) {
  std::vector<bool> touching(model.joints().size(), false);
  for (size_t f = 0; f < model.fingers().size(); ++f)
    if (contacting[f]) touching[model.fingers()[f].chain.back()] = true;
  return touching;
}

std::vector<FingerClearance> FingerClearances(const HandModel& model, const Eigen::Isometry3d& X_WL,
                                              const Eigen::VectorXd& theta, const GraspObject& object,
                                              const std::vector<bool>& contacting, bool bodies) {
  const bool with_bodies = bodies && !model.bodies().empty();
  std::vector<FingerClearance> out(model.fingers().size() + (with_bodies ? 1 : 0));
  if (with_bodies) AddBodyClearances(model, X_WL, theta, object, contacting, out);
  const std::vector<LinkCapsule> capsules = LinkCapsules(model);
  const std::vector<CapsuleApproach> approaches = CapsuleApproaches(model, capsules, X_WL, theta, object, contacting);
  for (size_t i = 0; i < capsules.size(); ++i) {
    if (with_bodies && !(contacting[capsules[i].finger] && capsules[i].distal(model))) continue;
    const CapsuleApproach& approach = approaches[i];
    FingerClearance& f = out[capsules[i].finger];
    if (approach.clearance < f.clearance) {
      f.clearance = approach.clearance;
      f.capsule = static_cast<int>(i);
      f.body = -1;
      f.shape = approach.shape;
      f.p_W = approach.nearest;
    }
  }
  return out;
}

}  // namespace grasp
