#pragma once

// The epigraph NLP of ARCHITECTURE.md §2 with the palm orientation fixed (private to the core):
//
//   x = [p_WL (3) | q_a (active variables) | t],   minimise −t
//   contact rows (3 per target):   p_WL + R_WL · p_LT(q) − p_WC = 0
//   dexterity rows (2 per joint):  t + (θ_i − θ_m,i)/Δθ_i ≤ 1,  t − (θ_i − θ_m,i)/Δθ_i ≤ 1
//   step rows (2 per active variable, only with a step bound b about q_ref, for streams):
//                                  ±(q_v − q_ref,v)/b ≤ 1
//
// Active variables are those that move a targeted finger; the others stay fixed (their joints
// are evaluated in DXT afterwards). Joint limits are not bounds: DXT < 0 outside them, so
// maximising t drives every joint inside when it can, and an infeasible start can recover.

#include <Eigen/Core>
#include <vector>

#include "grasp/inverse_kinematics.h"
#include "grasp/kinematics.h"

namespace grasp {

class GraspProblem {
 public:
  /// With step > 0, every active variable stays within `step` of q_ref (size num_variables).
  GraspProblem(const HandModel& model, const Eigen::Matrix3d& R_WL, const std::vector<FingerTarget>& targets,
               const Eigen::VectorXd& q_fixed, const Eigen::VectorXd* q_ref = nullptr, double step = 0.0);

  [[nodiscard]] int num_x() const { return 4 + static_cast<int>(active_.size()); }
  [[nodiscard]] int num_g() const {
    return 3 * num_targets() + 2 * static_cast<int>(dex_joints_.size()) + num_step_rows();
  }
  [[nodiscard]] int num_step_rows() const { return step_ > 0.0 ? 2 * static_cast<int>(active_.size()) : 0; }
  [[nodiscard]] int num_targets() const { return static_cast<int>(targets_.size()); }
  [[nodiscard]] int nnz_jacobian() const { return static_cast<int>(jac_rows_.size()); }
  [[nodiscard]] int nnz_hessian() const { return static_cast<int>(hess_rows_.size()); }
  [[nodiscard]] const HandModel& model() const { return model_; }
  [[nodiscard]] const Eigen::Matrix3d& R_WL() const { return R_WL_; }
  [[nodiscard]] const std::vector<FingerTarget>& targets() const { return targets_; }

  void Pack(const Eigen::Vector3d& p_WL, const Eigen::VectorXd& q, double t, double* x) const;
  /// q gets every variable (fixed ones from q_fixed).
  void Unpack(const double* x, Eigen::Vector3d& p_WL, Eigen::VectorXd& q, double& t) const;

  void ConstraintBounds(double* g_l, double* g_u, double infinity) const;
  void Constraints(const double* x, double* g);
  void JacobianStructure(int* rows, int* cols) const;
  void JacobianValues(const double* x, double* values);
  void HessianStructure(int* rows, int* cols) const;  ///< lower triangle
  /// Hessian of the Lagrangian σ·f + λᵀg (f is linear, so σ drops out).
  void HessianValues(const double* x, const double* lambda, double* values);

 private:
  void Update(const double* x);  // θ and fingertip kinematics at x

  const HandModel& model_;
  Eigen::Matrix3d R_WL_;
  std::vector<FingerTarget> targets_;
  std::vector<int> active_;      // hand variable of each x slot 3..
  std::vector<int> x_of_var_;    // x index of each hand variable, or -1
  std::vector<int> dex_joints_;  // joints driven by active variables
  Eigen::VectorXd q_;            // every variable
  Eigen::VectorXd theta_;
  std::vector<FingerKinematics> fk_;
  Eigen::MatrixXd H_chain_;
  std::vector<int> jac_rows_, jac_cols_;
  std::vector<int> hess_rows_, hess_cols_;
  Eigen::MatrixXi hess_index_;  // (row ≥ col) → position in values, or -1
  Eigen::VectorXd x_last_;       // the point θ and fk_ were computed at
  Eigen::VectorXd q_ref_;        // step rows: the reference posture
  double step_ = 0.0;
  bool have_x_ = false;
};

}  // namespace grasp
