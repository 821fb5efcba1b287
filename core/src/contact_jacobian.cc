#include "contact_jacobian.h"

#include "check.h"

namespace grasp {

ContactJacobian::ContactJacobian(const HandModel& model, const std::vector<FingerTarget>& targets,
                                 const Eigen::Isometry3d& X_WL)
    : theta(model.num_joints()),
      r(3 * static_cast<Eigen::Index>(targets.size())),
      J(3 * static_cast<Eigen::Index>(targets.size()), model.num_variables()),
      p_LT(targets.size()),
      fk(targets.size(), FingerKinematics(model)),
      model_(model),
      uses_(model.num_variables(), false) {
  for (const FingerTarget& t : targets) {
    GRASP_CHECK_ARG(t.finger >= 0 && t.finger < static_cast<int>(model.fingers().size()),
                    "target finger index " << t.finger << " out of range");
    fingers_.push_back(t.finger);
    p_WC_.push_back(t.p_WC);
    for (int v : model.fingers()[t.finger].variables) uses_[v] = true;
  }
  p_LC_.resize(p_WC_.size());
  SetPalm(X_WL);
}

void ContactJacobian::SetPalm(const Eigen::Isometry3d& X_WL) {
  const Eigen::Isometry3d X_LW = X_WL.inverse();
  for (size_t t = 0; t < p_WC_.size(); ++t) p_LC_[t] = X_LW * p_WC_[t];
}

void ContactJacobian::Evaluate(const Eigen::VectorXd& q) {
  model_.JointPositions(q, theta);
  J.setZero();
  for (size_t t = 0; t < fingers_.size(); ++t) {
    const Eigen::Index row = 3 * static_cast<Eigen::Index>(t);
    ComputeFingerKinematics(model_, fingers_[t], theta, fk[t]);
    p_LT[t] = fk[t].p_LT;
    r.segment<3>(row) = fk[t].p_LT - p_LC_[t];
    AddVariableJacobian(model_, fingers_[t], fk[t], J.middleRows<3>(row));
  }
}

double ContactJacobian::MaxResidual() const {
  double m = 0.0;
  for (Eigen::Index t = 0; t < r.size() / 3; ++t) m = std::max(m, r.segment<3>(3 * t).norm());
  return m;
}

}  // namespace grasp
