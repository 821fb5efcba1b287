#pragma once

// Stacked fingertip-to-contact residuals and their Jacobian with respect to the hand variables q,
// in the palm link frame L, for a fixed palm pose (private to the core).

#include <Eigen/Core>
#include <vector>

#include "grasp/inverse_kinematics.h"
#include "grasp/kinematics.h"

namespace grasp {

class ContactJacobian {
 public:
  ContactJacobian(const HandModel& model, const std::vector<FingerTarget>& targets,
                  const Eigen::Isometry3d& X_WL);

  /// The palm moved: the contacts again in L.
  void SetPalm(const Eigen::Isometry3d& X_WL);
  /// Fills theta, p_LT, fk, r = p_LT − p_LC (3m) and J = ∂r/∂q (3m × num_variables).
  void Evaluate(const Eigen::VectorXd& q);
  [[nodiscard]] double MaxResidual() const;
  [[nodiscard]] bool uses_variable(int v) const { return uses_[v]; }

  Eigen::VectorXd theta;
  Eigen::VectorXd r;
  Eigen::MatrixXd J;
  std::vector<Eigen::Vector3d> p_LT;
  std::vector<FingerKinematics> fk;

 private:
  const HandModel& model_;
  std::vector<int> fingers_;
  std::vector<Eigen::Vector3d> p_WC_, p_LC_;
  std::vector<bool> uses_;
};

}  // namespace grasp
