#include "grasp/pre_grasp.h"

#include <Eigen/QR>
#include <algorithm>
#include <cmath>

#include "grasp/collision.h"
#include "grasp/inverse_kinematics.h"
#include "grasp/kinematics.h"
#include "grasp/plan_types.h"

namespace grasp {
namespace {

// The IK reaches a point to 1e-10 m; a pre-grasp fingertip counts as placed within this.
constexpr double kPlaced = 1e-9;

Eigen::Vector3d AnyPerpendicular(const Eigen::Vector3d& w) {
  const Eigen::Vector3d e = std::abs(w.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  return w.cross(e).normalized();
}

// w first, then 8 directions at 30° and 8 at 60° from it.
std::vector<Eigen::Vector3d> Cone(const Eigen::Vector3d& w) {
  std::vector<Eigen::Vector3d> out{w};
  const Eigen::Vector3d u = AnyPerpendicular(w), v = w.cross(u);
  for (double tilt : {M_PI / 6.0, M_PI / 3.0})
    for (int k = 0; k < 8; ++k) {
      const double phi = 2.0 * M_PI * k / 8.0;
      out.push_back(std::cos(tilt) * w + std::sin(tilt) * (std::cos(phi) * u + std::sin(phi) * v));
    }
  return out;
}

// Every link of every finger at least `clearance` from the object, the tip ends of the fingers
// still at their contacts (`touching`, per finger of the model) exempt as in the grasp.
bool Clear(const HandModel& model, const Eigen::Isometry3d& X_WL, const Eigen::VectorXd& theta,
           const GraspObject* object, double clearance, const std::vector<bool>& touching) {
  if (object == nullptr || object->empty()) return true;
  for (const FingerClearance& f : FingerClearances(model, X_WL, theta, *object, touching))
    if (!(f.clearance >= clearance - kClearanceTolerance)) return false;
  return true;
}

Eigen::Vector3d Centroid(const std::vector<PreGraspContact>& contacts) {
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (const PreGraspContact& c : contacts) centroid += c.p_WC;
  return centroid / static_cast<double>(contacts.size());
}

// The direction a fingertip withdraws along from contact k.
Eigen::Vector3d Withdrawal(const std::vector<PreGraspContact>& contacts, size_t k, const Eigen::Vector3d& centroid,
                           const Eigen::Vector3d& p_WL, const GraspObject* object) {
  const PreGraspContact& c = contacts[k];
  if (c.n_W && c.n_W->norm() > 0.0) return c.n_W->normalized();
  if (object != nullptr && !object->empty()) {
    Eigen::Vector3d gradient;
    SignedDistance(*object, c.p_WC, &gradient);
    if (gradient.allFinite() && gradient.norm() > 0.5) return gradient.normalized();
  }
  Eigen::Vector3d away = c.p_WC - centroid;
  if (contacts.size() < 2 || away.norm() < 1e-9) away = p_WL - c.p_WC;
  return away.norm() > 1e-12 ? away.normalized() : Eigen::Vector3d::UnitZ();
}

// The finger's own opening: its variables that move no other finger (shared ones, such as a
// Barrett spread, stay) are moved along the least-squares joint direction that takes the fingertip
// along w (an underactuated finger's tip follows its one curve), within the limits, until the tip
// is `distance` from the contact, then bisected onto that sphere. False when the limits or the
// finger's reach stop it first.
bool OpenAlongTheFinger(const HandModel& model, const Eigen::Isometry3d& X_WL, int finger, const Eigen::Vector3d& p_WC,
                        const Eigen::Vector3d& w, double distance, Eigen::VectorXd& q) {
  std::vector<int> own;
  for (int v : model.fingers()[finger].variables) {
    bool shared = false;
    for (size_t f = 0; f < model.fingers().size(); ++f)
      if (static_cast<int>(f) != finger)
        for (int u : model.fingers()[f].variables) shared = shared || u == v;
    if (!shared) own.push_back(v);
  }
  if (own.empty()) return false;
  Eigen::VectorXd lo, hi;
  model.VariableBounds(lo, hi);
  FingerKinematics fk(model);
  const auto tip_distance = [&](const Eigen::VectorXd& at) {
    return (X_WL * FingertipPosition(model, finger, model.JointPositions(at)) - p_WC).norm();
  };
  const Eigen::Vector3d w_L = X_WL.linear().transpose() * w;
  Eigen::VectorXd x = q;
  double reach = tip_distance(x);
  for (int it = 0; it < 400; ++it) {
    ComputeFingerKinematics(model, finger, model.JointPositions(x), fk);
    const Eigen::Matrix3Xd J_q = VariableJacobian(model, finger, fk);
    Eigen::MatrixXd J(3, static_cast<Eigen::Index>(own.size()));
    for (size_t k = 0; k < own.size(); ++k) J.col(static_cast<Eigen::Index>(k)) = J_q.col(own[k]);
    Eigen::VectorXd dq = J.completeOrthogonalDecomposition().solve(w_L);
    if (!dq.allFinite() || dq.norm() < 1e-12) return false;
    dq *= 0.02 / dq.cwiseAbs().maxCoeff();  // at most 0.02 rad (or m) per variable per step
    Eigen::VectorXd next = x;
    for (size_t k = 0; k < own.size(); ++k)
      next[own[k]] = std::clamp(x[own[k]] + dq[static_cast<Eigen::Index>(k)], lo[own[k]], hi[own[k]]);
    const double next_reach = tip_distance(next);
    if (next_reach >= distance) {  // bisect on the segment x → next
      Eigen::VectorXd a = x, b = next;
      for (int k = 0; k < 60 && std::abs(tip_distance(b) - distance) > 1e-11; ++k) {
        const Eigen::VectorXd m = 0.5 * (a + b);
        (tip_distance(m) < distance ? a : b) = m;
      }
      if (std::abs(tip_distance(b) - distance) > kPlaced) return false;
      q = b;
      return true;
    }
    if (!(next_reach > reach + 1e-12)) return false;  // stopped by a limit or turning back
    x = next;
    reach = next_reach;
  }
  return false;
}

}  // namespace

PreGrasp ComputePreGrasp(const HandModel& model, const Eigen::Isometry3d& X_WL, const Eigen::VectorXd& q,
                         const std::vector<PreGraspContact>& contacts, double distance, const GraspObject* object,
                         double clearance, const std::optional<Eigen::Vector3d>& approach_axis_W) {
  PreGrasp out;
  out.q = q;
  out.theta = model.JointPositions(q);
  if (contacts.empty()) return out;
  const Eigen::Vector3d centroid = Centroid(contacts);
  // Finger by finger, each placed with those before it (they may share variables), every finger's
  // pre-grasp point solved together from the grasp posture.
  // From the grasp posture a point 2 cm away is a few iterations off; one the finger cannot reach
  // within its limits is given up soon (the unbounded phase would only confirm it).
  IkOptions ik_options;
  ik_options.max_iterations = 30;
  ik_options.unbounded_phase = false;
  std::vector<FingerTarget> placed;
  bool all_placed = true;
  std::vector<bool> touching(model.fingers().size(), false);
  for (const PreGraspContact& c : contacts) touching[c.finger] = true;
  for (size_t k = 0; k < contacts.size(); ++k) {
    touching[contacts[k].finger] = false;
    bool found = false;
    const Eigen::Vector3d withdrawal = Withdrawal(contacts, k, centroid, X_WL.translation(), object);
    for (const Eigen::Vector3d& w : Cone(withdrawal)) {
      // This finger alone first (the usual case: it shares no variable with those placed), else
      // together with them.
      const FingerTarget target{contacts[k].finger, contacts[k].p_WC + distance * w};
      IkResult ik = SolveFingerIk(model, X_WL, {target}, out.q, ik_options);
      const Eigen::VectorXd theta_alone = model.JointPositions(ik.q);
      bool kept = true;
      for (const FingerTarget& t : placed)
        kept = kept && (X_WL * FingertipPosition(model, t.finger, theta_alone) - t.p_WC).norm() <= kPlaced;
      std::vector<FingerTarget> trial = placed;
      trial.push_back(target);
      if (!kept) ik = SolveFingerIk(model, X_WL, trial, out.q, ik_options);
      bool ok = ik.within_limits;
      for (double r : ik.residual) ok = ok && r <= kPlaced;
      if (!ok || !Clear(model, X_WL, model.JointPositions(ik.q), object, clearance, touching)) continue;
      placed = trial;
      out.q = ik.q;
      found = true;
      break;
    }
    if (!found) {  // along the finger's own opening
      Eigen::VectorXd opened = out.q;
      if (OpenAlongTheFinger(model, X_WL, contacts[k].finger, contacts[k].p_WC, withdrawal, distance, opened) &&
          Clear(model, X_WL, model.JointPositions(opened), object, clearance, touching)) {
        out.q = opened;
        placed.push_back({contacts[k].finger, X_WL * FingertipPosition(model, contacts[k].finger,
                                                                        model.JointPositions(opened))});
        found = true;
      }
    }
    if (!found) {  // the finger stays where the grasp has it; the pre-grasp is not reached
      all_placed = false;
      touching[contacts[k].finger] = true;
      placed.push_back({contacts[k].finger, contacts[k].p_WC});
    }
  }
  out.theta = model.JointPositions(out.q);
  out.reached = all_placed;
  for (const PreGraspContact& c : contacts) out.p_WT.push_back(X_WL * FingertipPosition(model, c.finger, out.theta));

  Eigen::Vector3d a0 = approach_axis_W ? Eigen::Vector3d(-*approach_axis_W) : Eigen::Vector3d(X_WL.translation() - centroid);
  a0 = a0.norm() > 1e-9 ? a0.normalized() : Eigen::Vector3d(X_WL.linear().col(2));
  out.approach_direction = a0;
  for (const Eigen::Vector3d& a : Cone(a0)) {
    bool clear = true;
    for (int s = 0; s <= 4 && clear; ++s) {
      Eigen::Isometry3d moved = X_WL;
      moved.translation() += (distance * s / 4.0) * a;
      clear = Clear(model, moved, out.theta, object, clearance, touching);
    }
    if (clear) {
      out.approach_direction = a;
      out.approach_clear = true;
      break;
    }
  }
  return out;
}

}  // namespace grasp
