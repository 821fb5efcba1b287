#pragma once

// An independent check of a plan against its object (tests only): the hand's link centre lines
// by forward kinematics of this file's own (joint frames composed one by one, not the library's
// FingerKinematics), sampled every `spacing` metres, each point's signed distance to the object
// minus its finger's link radius; a contacting finger's distal link leaves out its exempt tip end
// (the centre-line points within collision.h's kTipExemptRadii link radii of the fingertip).
// Sampling can miss at most spacing/2 of a penetration at a box's edge (the distance is
// 1-Lipschitz); at a smooth surface far less.
//
// And random objects through a case's contacts: a sphere or a turned box with the contacts moved
// onto its surface.

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <utility>
#include <vector>

#include "grasp/collision.h"
#include "grasp/dexterity.h"
#include "grasp/hand_model.h"
#include "grasp/object.h"
#include "grasp/planner.h"
#include "test_util.h"

namespace grasp::testing {

struct SampledClearance {
  double least = std::numeric_limits<double>::infinity();
  Eigen::Vector3d where = Eigen::Vector3d::Zero();
  std::vector<std::pair<Eigen::Vector3d, double>> points;  ///< every checked point and its link radius
};

inline SampledClearance ReferenceClearance(const HandModel& model, const PlanRequest& request,
                                           const Eigen::Isometry3d& X_WL, const Eigen::VectorXd& theta,
                                           double spacing = 1e-4) {
  SampledClearance out;
  std::vector<bool> contacting(model.fingers().size(), false);
  for (const ContactPoint& c : request.contacts) contacting[model.FindFinger(c.finger)] = true;
  for (size_t f = 0; f < model.fingers().size(); ++f) {
    const Finger& finger = model.fingers()[f];
    std::vector<Eigen::Vector3d> chain;  // joint origins, then the fingertip, in world
    Eigen::Isometry3d X = X_WL;
    for (int j : finger.chain) {
      const Joint& joint = model.joints()[j];
      X = X * joint.X_AJ;
      chain.push_back(X.translation());
      if (joint.type == JointType::kRevolute) {
        X.rotate(Eigen::AngleAxisd(theta[j], joint.axis_J.normalized()));
      } else {
        X.translate(theta[j] * joint.axis_J.normalized());
      }
    }
    const Eigen::Vector3d tip = X * finger.p_ET;
    chain.push_back(tip);
    const double r = finger.link_radius;
    const double exempt = contacting[f] ? kTipExemptRadii * r : 0.0;
    size_t from = 0;
    for (size_t to = 1; to < chain.size(); ++to) {
      const Eigen::Vector3d a = chain[from], b = chain[to];
      const double length = (b - a).norm();
      if (length < 1e-9 && to + 1 < chain.size()) continue;  // coinciding joint origins: no link
      const bool distal = to + 1 == chain.size();
      // The checked part: all of it, or up to the exempt end's start (the last point checked).
      const double checked = distal ? std::max(0.0, length - exempt) : length;
      if (distal && checked <= 0.0) continue;
      const Eigen::Vector3d end = a + (length > 0.0 ? checked / length : 0.0) * (b - a);
      const int n = std::max(1, static_cast<int>(std::ceil(checked / spacing)));
      for (int k = 0; k <= n; ++k) {
        const Eigen::Vector3d p = a + (static_cast<double>(k) / n) * (end - a);
        const double c = SignedDistance(request.object, p) - r;
        out.points.emplace_back(p, r);
        if (c < out.least) {
          out.least = c;
          out.where = p;
        }
      }
      from = to;
    }
  }
  return out;
}

/// A random case with an object through its contacts, made so that a clear grasp may exist: the
/// case of MakeRandomCase with a random two (`pinch`) or three fingers in contact, the others at
/// mid-range as the planner keeps them, and
/// - pinch: a box whose two opposite faces hold the two contacts at their centres (its other two
///   edges 5–30 mm, turned about the line between the contacts);
/// - three fingers: a sphere through the three contacts (its centre on their circle's axis);
/// each chosen among 64 such objects as the one the generating posture clears most (its least
/// clearance by ReferenceClearance, which may still be negative: such a case tests COLLIDING).
inline RandomCase MakeObjectCase(const HandModel& model, std::mt19937_64& rng, bool pinch) {
  RandomCase c = MakeRandomCase(model, rng);
  const int fingers = static_cast<int>(model.fingers().size());
  const int wanted = std::min(fingers, pinch ? 2 : 3);
  std::vector<int> order(fingers);
  for (int f = 0; f < fingers; ++f) order[f] = f;
  std::shuffle(order.begin(), order.end(), rng);
  order.resize(wanted);
  std::sort(order.begin(), order.end());
  std::vector<bool> used(model.num_variables(), false);
  for (int f : order)
    for (int v : model.fingers()[f].variables) used[v] = true;
  const Eigen::VectorXd mid = model.MidRangeVariables();
  for (int v = 0; v < model.num_variables(); ++v)
    if (!used[v]) c.q[v] = mid[v];
  const Eigen::VectorXd theta = model.JointPositions(c.q);
  c.dexterity = HandDexterity(model, theta);
  std::vector<ContactPoint> contacts;
  for (const ContactPoint& p : c.request.contacts)
    if (std::find(order.begin(), order.end(), model.FindFinger(p.finger)) != order.end()) contacts.push_back(p);
  c.request.contacts = contacts;
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  double best = -std::numeric_limits<double>::infinity();
  GraspObject chosen;
  for (int trial = 0; trial < 64; ++trial) {
    PlanRequest r = c.request;
    if (contacts.size() == 2) {
      const Eigen::Vector3d a = contacts[0].p_WC, b = contacts[1].p_WC;
      const Eigen::Vector3d u = (b - a).normalized();
      const Eigen::Vector3d v = u.unitOrthogonal();
      const double turn = 2.0 * M_PI * unit(rng);
      Eigen::Matrix3d R;
      R.col(0) = u;
      R.col(1) = Eigen::AngleAxisd(turn, u) * v;
      R.col(2) = R.col(0).cross(R.col(1));
      Eigen::Isometry3d X_WB = Eigen::Isometry3d::Identity();
      X_WB.linear() = R;
      X_WB.translation() = 0.5 * (a + b);
      const double e1 = 0.005 + 0.025 * unit(rng), e2 = 0.005 + 0.025 * unit(rng);
      r.object.shapes = {ObjectShape::Box(X_WB, Eigen::Vector3d((b - a).norm(), e1, e2))};
    } else if (contacts.size() >= 3) {
      const Eigen::Vector3d a = contacts[0].p_WC, b = contacts[1].p_WC, d = contacts[2].p_WC;
      // The circumcentre of the three contacts and their plane's normal.
      const Eigen::Vector3d ab = b - a, ad = d - a, n = ab.cross(ad);
      const Eigen::Vector3d centre =
          a + (ad.squaredNorm() * n.cross(ab) + ab.squaredNorm() * ad.cross(n)) / (2.0 * n.squaredNorm());
      const double offset = 0.1 * (2.0 * unit(rng) - 1.0);
      const Eigen::Vector3d o = centre + offset * n.normalized();
      r.object.shapes = {ObjectShape::Sphere(o, (a - o).norm())};
    } else {  // one finger: a sphere of 1-3 cm beyond its tip, away from the human palm
      const Eigen::Vector3d away = (contacts[0].p_WC - r.human->X_WH.translation()).normalized();
      const double radius = 0.01 + 0.02 * unit(rng);
      r.object.shapes = {ObjectShape::Sphere(contacts[0].p_WC + radius * away, radius)};
    }
    const double clearance = ReferenceClearance(model, r, c.X_WL, theta, 1e-3).least;
    if (clearance > best) {
      best = clearance;
      chosen = r.object;
    }
  }
  c.request.object = chosen;
  return c;
}

}  // namespace grasp::testing
