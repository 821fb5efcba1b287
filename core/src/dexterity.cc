#include "grasp/dexterity.h"

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <limits>

#include "check.h"
#include "grasp/kinematics.h"

namespace grasp {

double JointDexterity(double theta, double lower, double upper) {
  const double mid = 0.5 * (upper + lower);
  const double half = 0.5 * (upper - lower);
  // Finite for every finite θ: far outside a narrow range the quotient overflows, and -inf would
  // reach answers (and JSON) as a non-number; the lowest double keeps the order.
  return std::max(1.0 - std::abs(theta - mid) / half, std::numeric_limits<double>::lowest());
}

double HandDexterity(const HandModel& model, const Eigen::VectorXd& theta, int* limiting_joint) {
  double best = std::numeric_limits<double>::infinity();
  int arg = -1;
  for (int i = 0; i < model.num_joints(); ++i) {
    const Joint& j = model.joints()[i];
    const double d = JointDexterity(theta[i], j.lower, j.upper);
    if (d < best) {
      best = d;
      arg = i;
    }
  }
  if (limiting_joint != nullptr) *limiting_joint = arg;
  return best;
}

Eigen::VectorXd JointDexterities(const HandModel& model, const Eigen::VectorXd& theta) {
  Eigen::VectorXd d(model.num_joints());
  for (int i = 0; i < model.num_joints(); ++i) {
    const Joint& j = model.joints()[i];
    d[i] = JointDexterity(theta[i], j.lower, j.upper);
  }
  return d;
}

bool WithinLimits(const HandModel& model, const Eigen::VectorXd& theta) {
  for (int i = 0; i < model.num_joints(); ++i) {
    const Joint& j = model.joints()[i];
    if (!(theta[i] >= j.lower && theta[i] <= j.upper)) return false;
  }
  return true;
}

DexterityReport EvaluateDexterity(const HandModel& model, const Eigen::VectorXd& theta) {
  GRASP_CHECK_ARG(theta.size() == model.num_joints(),
                  "joint positions: expected " << model.num_joints() << " values, got " << theta.size());
  for (int i = 0; i < theta.size(); ++i)
    GRASP_CHECK_ARG(std::isfinite(theta[i]),
                    "joint '" << model.joints()[i].name << "': position is not finite");
  DexterityReport r;
  r.joint_dexterity = JointDexterities(model, theta);
  r.within_limits = WithinLimits(model, theta);
  r.dexterity = HandDexterity(model, theta, &r.limiting_joint);

  FingerKinematics fk(model);
  for (int f = 0; f < static_cast<int>(model.fingers().size()); ++f) {
    const Finger& finger = model.fingers()[f];
    ComputeFingerKinematics(model, f, theta, fk);
    const Eigen::Matrix3Xd J_q = VariableJacobian(model, f, fk);
    Eigen::MatrixXd J(3, static_cast<Eigen::Index>(finger.variables.size()));
    for (size_t v = 0; v < finger.variables.size(); ++v) J.col(static_cast<Eigen::Index>(v)) = J_q.col(finger.variables[v]);
    const Eigen::VectorXd s = Eigen::JacobiSVD<Eigen::MatrixXd>(J).singularValues();
    FingerMeasures m;
    if (s.size() > 0) {
      m.manipulability = s.prod();
      m.inverse_condition_number = s[0] > 0.0 ? s[s.size() - 1] / s[0] : 0.0;
    }
    r.fingers.push_back(m);
  }
  return r;
}

}  // namespace grasp
