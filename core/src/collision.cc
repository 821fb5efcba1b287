#include "grasp/collision.h"

#include <algorithm>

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

std::vector<WorldCapsule> WorldCapsules(const HandModel& model, const Eigen::Isometry3d& X_WL,
                                        const Eigen::VectorXd& theta, const GraspObject& object,
                                        const std::vector<bool>& contacting) {
  std::vector<WorldCapsule> out;
  FingerKinematics fk(model);
  int computed = -1;
  for (const LinkCapsule& c : LinkCapsules(model)) {
    if (c.finger != computed) {
      ComputeFingerKinematics(model, c.finger, theta, fk);
      computed = c.finger;
    }
    WorldCapsule w;
    w.finger = c.finger;
    w.a = X_WL * ChainPoint(fk, c.from);
    w.b = X_WL * ChainPoint(fk, c.to);
    w.checked_b = w.a + (1.0 - ExemptFraction(model, c, contacting[c.finger])) * (w.b - w.a);
    w.radius = c.radius;
    if (ExemptFraction(model, c, contacting[c.finger]) < 1.0)
      for (const ObjectShape& s : object.shapes)
        w.clearance = std::min(w.clearance, SegmentDistance(s, w.a, w.checked_b).distance - c.radius);
    out.push_back(w);
  }
  return out;
}

std::vector<FingerClearance> FingerClearances(const HandModel& model, const Eigen::Isometry3d& X_WL,
                                              const Eigen::VectorXd& theta, const GraspObject& object,
                                              const std::vector<bool>& contacting) {
  std::vector<FingerClearance> out(model.fingers().size());
  FingerKinematics fk(model);
  int computed = -1;
  const std::vector<LinkCapsule> capsules = LinkCapsules(model);
  for (size_t i = 0; i < capsules.size(); ++i) {
    const LinkCapsule& c = capsules[i];
    const double exempt = ExemptFraction(model, c, contacting[c.finger]);
    if (exempt >= 1.0) continue;
    if (c.finger != computed) {
      ComputeFingerKinematics(model, c.finger, theta, fk);
      computed = c.finger;
    }
    const Eigen::Vector3d a = X_WL * ChainPoint(fk, c.from);
    const Eigen::Vector3d b = a + (1.0 - exempt) * (X_WL * ChainPoint(fk, c.to) - a);
    for (size_t s = 0; s < object.shapes.size(); ++s) {
      const SegmentApproach hit = SegmentDistance(object.shapes[s], a, b);
      FingerClearance& f = out[c.finger];
      if (hit.distance - c.radius < f.clearance) {
        f.clearance = hit.distance - c.radius;
        f.capsule = static_cast<int>(i);
        f.shape = static_cast<int>(s);
        f.p_W = a + hit.s * (b - a);
      }
    }
  }
  return out;
}

}  // namespace grasp
