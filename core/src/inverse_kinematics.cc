#include "grasp/inverse_kinematics.h"

#include <Eigen/Cholesky>
#include <algorithm>

#include "check.h"
#include "contact_jacobian.h"

namespace grasp {
namespace {

// Levenberg–Marquardt on ½‖r(q)‖², optionally projecting every iterate onto [lo, hi].
void LevenbergMarquardt(ContactJacobian& cj, const Eigen::VectorXd& lo, const Eigen::VectorXd& hi,
                        bool project, const IkOptions& options, Eigen::VectorXd& q) {
  if (project) q = q.cwiseMax(lo).cwiseMin(hi);
  cj.Evaluate(q);
  double cost = cj.r.squaredNorm();
  double lambda = 1e-3;
  const Eigen::Index n = q.size();
  Eigen::VectorXd trial(n);
  Eigen::MatrixXd A(n, n);
  Eigen::VectorXd g(n);
  for (int it = 0; it < options.max_iterations; ++it) {
    if (cj.MaxResidual() <= options.tolerance) return;
    A.noalias() = cj.J.transpose() * cj.J;
    g.noalias() = cj.J.transpose() * cj.r;
    const Eigen::VectorXd diag = A.diagonal();
    bool improved = false;
    while (lambda < 1e12) {
      Eigen::MatrixXd M = A;
      M.diagonal() += lambda * (diag.array() + 1e-9).matrix();
      trial = q - M.ldlt().solve(g);
      if (project) trial = trial.cwiseMax(lo).cwiseMin(hi);
      cj.Evaluate(trial);
      const double trial_cost = cj.r.squaredNorm();
      if (trial_cost < cost) {
        const double step = (trial - q).norm();
        q = trial;
        cost = trial_cost;
        lambda = std::max(lambda / 3.0, 1e-12);
        improved = step > 1e-15;
        break;
      }
      lambda *= 4.0;
    }
    if (!improved) break;
  }
  cj.Evaluate(q);
}

}  // namespace

IkResult SolveFingerIk(const HandModel& model, const Eigen::Isometry3d& X_WL,
                       const std::vector<FingerTarget>& targets, const Eigen::VectorXd& q_seed,
                       const IkOptions& options) {
  GRASP_CHECK_ARG(q_seed.size() == model.num_variables(),
                  "ik seed: expected " << model.num_variables() << " variables, got " << q_seed.size());
  GRASP_CHECK_ARG(q_seed.allFinite(), "ik seed: not finite");
  ContactJacobian cj(model, targets, X_WL);
  Eigen::VectorXd lo, hi;
  model.VariableBounds(lo, hi);
  // Only the targeted fingers' variables move.
  Eigen::VectorXd q = q_seed;
  for (int v = 0; v < model.num_variables(); ++v) {
    if (!cj.uses_variable(v)) lo[v] = hi[v] = q[v];
  }
  Eigen::VectorXd q_free_lo = lo, q_free_hi = hi;
  for (int v = 0; v < model.num_variables(); ++v) {
    if (cj.uses_variable(v)) {
      q_free_lo[v] = -std::numeric_limits<double>::infinity();
      q_free_hi[v] = std::numeric_limits<double>::infinity();
    }
  }
  LevenbergMarquardt(cj, lo, hi, true, options, q);
  if (cj.MaxResidual() > options.tolerance) {
    LevenbergMarquardt(cj, q_free_lo, q_free_hi, false, options, q);
  }

  IkResult result;
  result.q = q;
  cj.Evaluate(q);
  result.reached = cj.MaxResidual() <= options.tolerance;
  for (size_t t = 0; t < targets.size(); ++t) {
    result.residual.push_back(cj.r.segment<3>(static_cast<Eigen::Index>(3 * t)).norm());
    result.p_WT.push_back(X_WL * cj.p_LT[t]);
  }
  const Eigen::VectorXd theta = model.JointPositions(q);
  result.within_limits = true;
  for (int i = 0; i < model.num_joints(); ++i) {
    const Joint& j = model.joints()[i];
    if (theta[i] < j.lower || theta[i] > j.upper) result.within_limits = false;
  }
  return result;
}

}  // namespace grasp
