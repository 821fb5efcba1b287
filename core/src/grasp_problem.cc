#include "grasp_problem.h"

#include <algorithm>

#include "check.h"

namespace grasp {

GraspProblem::GraspProblem(const HandModel& model, const Eigen::Matrix3d& R_WL,
                           const std::vector<FingerTarget>& targets, const Eigen::VectorXd& q_fixed,
                           const Eigen::VectorXd* q_ref, double step)
    : model_(model),
      R_WL_(R_WL),
      targets_(targets),
      x_of_var_(model.num_variables(), -1),
      q_(q_fixed),
      theta_(model.num_joints()),
      fk_(targets.size(), FingerKinematics(model)),
      H_chain_(model.max_chain_length(), model.max_chain_length()) {
  GRASP_CHECK_LOGIC(q_fixed.size() == model.num_variables(), "q_fixed has the wrong size");
  if (q_ref != nullptr && step > 0.0) {
    GRASP_CHECK_LOGIC(q_ref->size() == model.num_variables(), "q_ref has the wrong size");
    q_ref_ = *q_ref;
    step_ = step;
  }
  for (const FingerTarget& t : targets_)
    for (int v : model_.fingers()[t.finger].variables) x_of_var_[v] = 0;
  for (int v = 0; v < model_.num_variables(); ++v) {
    if (x_of_var_[v] == 0) {
      x_of_var_[v] = 3 + static_cast<int>(active_.size());
      active_.push_back(v);
    }
  }
  for (int i = 0; i < model_.num_joints(); ++i)
    if (x_of_var_[model_.joints()[i].variable] >= 0) dex_joints_.push_back(i);
  const int t_index = num_x() - 1;

  // Jacobian structure: contact rows, then dexterity rows.
  for (int k = 0; k < num_targets(); ++k) {
    for (int a = 0; a < 3; ++a) {
      jac_rows_.push_back(3 * k + a);
      jac_cols_.push_back(a);
    }
    for (int v : model_.fingers()[targets_[k].finger].variables) {
      for (int a = 0; a < 3; ++a) {
        jac_rows_.push_back(3 * k + a);
        jac_cols_.push_back(x_of_var_[v]);
      }
    }
  }
  for (size_t d = 0; d < dex_joints_.size(); ++d) {
    const int x = x_of_var_[model_.joints()[dex_joints_[d]].variable];
    for (int s = 0; s < 2; ++s) {
      const int row = 3 * num_targets() + 2 * static_cast<int>(d) + s;
      jac_rows_.push_back(row);
      jac_cols_.push_back(x);
      jac_rows_.push_back(row);
      jac_cols_.push_back(t_index);
    }
  }

  const int first_step_row = 3 * num_targets() + 2 * static_cast<int>(dex_joints_.size());
  for (int r = 0; r < num_step_rows(); ++r) {
    jac_rows_.push_back(first_step_row + r);
    jac_cols_.push_back(3 + r / 2);
  }

  // Hessian structure: pairs of active variables that move the same targeted finger.
  hess_index_ = Eigen::MatrixXi::Constant(num_x(), num_x(), -1);
  x_last_.resize(static_cast<Eigen::Index>(active_.size()));
  for (const FingerTarget& t : targets_) {
    const auto& vars = model_.fingers()[t.finger].variables;
    for (int a : vars) {
      for (int b : vars) {
        const int r = std::max(x_of_var_[a], x_of_var_[b]);
        const int c = std::min(x_of_var_[a], x_of_var_[b]);
        if (hess_index_(r, c) < 0) {
          hess_index_(r, c) = static_cast<int>(hess_rows_.size());
          hess_rows_.push_back(r);
          hess_cols_.push_back(c);
        }
      }
    }
  }
}

void GraspProblem::Pack(const Eigen::Vector3d& p_WL, const Eigen::VectorXd& q, double t, double* x) const {
  for (int a = 0; a < 3; ++a) x[a] = p_WL[a];
  for (size_t i = 0; i < active_.size(); ++i) x[3 + i] = q[active_[i]];
  x[num_x() - 1] = t;
}

void GraspProblem::Unpack(const double* x, Eigen::Vector3d& p_WL, Eigen::VectorXd& q, double& t) const {
  p_WL << x[0], x[1], x[2];
  q = q_;
  for (size_t i = 0; i < active_.size(); ++i) q[active_[i]] = x[3 + i];
  t = x[num_x() - 1];
}

void GraspProblem::ConstraintBounds(double* g_l, double* g_u, double infinity) const {
  for (int r = 0; r < 3 * num_targets(); ++r) g_l[r] = g_u[r] = 0.0;
  for (int r = 3 * num_targets(); r < num_g(); ++r) {
    g_l[r] = -infinity;
    g_u[r] = 1.0;
  }
}

void GraspProblem::Update(const double* x) {
  // Solvers ask for values, Jacobian and Hessian at the same point one after the other.
  // Only the joint variables matter (slots 3 .. num_x() − 2).
  const double* first = x + 3;
  const double* last = x + num_x() - 1;
  if (have_x_ && std::equal(first, last, x_last_.data())) return;
  std::copy(first, last, x_last_.data());
  have_x_ = true;
  for (size_t i = 0; i < active_.size(); ++i) q_[active_[i]] = x[3 + i];
  model_.JointPositions(q_, theta_);
  for (int k = 0; k < num_targets(); ++k) ComputeFingerKinematics(model_, targets_[k].finger, theta_, fk_[k]);
}

void GraspProblem::Constraints(const double* x, double* g) {
  Update(x);
  const Eigen::Vector3d p(x[0], x[1], x[2]);
  for (int k = 0; k < num_targets(); ++k)
    Eigen::Map<Eigen::Vector3d>(g + 3 * k) = p + R_WL_ * fk_[k].p_LT - targets_[k].p_WC;
  const double t = x[num_x() - 1];
  for (size_t d = 0; d < dex_joints_.size(); ++d) {
    const Joint& j = model_.joints()[dex_joints_[d]];
    const double s = (theta_[dex_joints_[d]] - j.mid()) / j.half_range();
    g[3 * num_targets() + 2 * d] = t + s;
    g[3 * num_targets() + 2 * d + 1] = t - s;
  }
  const int first_step_row = 3 * num_targets() + 2 * static_cast<int>(dex_joints_.size());
  for (int r = 0; r < num_step_rows(); r += 2) {
    const double u = (x[3 + r / 2] - q_ref_[active_[r / 2]]) / step_;
    g[first_step_row + r] = u;
    g[first_step_row + r + 1] = -u;
  }
}

void GraspProblem::JacobianStructure(int* rows, int* cols) const {
  std::copy(jac_rows_.begin(), jac_rows_.end(), rows);
  std::copy(jac_cols_.begin(), jac_cols_.end(), cols);
}

void GraspProblem::JacobianValues(const double* x, double* values) {
  Update(x);
  int e = 0;
  for (int k = 0; k < num_targets(); ++k) {
    for (int a = 0; a < 3; ++a) values[e++] = 1.0;
    const Finger& f = model_.fingers()[targets_[k].finger];
    for (int v : f.variables) {
      Eigen::Vector3d column = Eigen::Vector3d::Zero();
      for (int c = 0; c < fk_[k].size; ++c) {
        const Joint& j = model_.joints()[f.chain[c]];
        if (j.variable == v) column += j.multiplier * fk_[k].J_LT.col(c);
      }
      Eigen::Map<Eigen::Vector3d>(values + e) = R_WL_ * column;
      e += 3;
    }
  }
  for (int joint : dex_joints_) {
    const Joint& j = model_.joints()[joint];
    const double ds = j.multiplier / j.half_range();
    values[e++] = ds;
    values[e++] = 1.0;
    values[e++] = -ds;
    values[e++] = 1.0;
  }
  for (int r = 0; r < num_step_rows(); ++r) values[e++] = (r % 2 == 0 ? 1.0 : -1.0) / step_;
}

void GraspProblem::HessianStructure(int* rows, int* cols) const {
  std::copy(hess_rows_.begin(), hess_rows_.end(), rows);
  std::copy(hess_cols_.begin(), hess_cols_.end(), cols);
}

void GraspProblem::HessianValues(const double* x, const double* lambda, double* values) {
  Update(x);
  std::fill(values, values + nnz_hessian(), 0.0);
  for (int k = 0; k < num_targets(); ++k) {
    const Eigen::Vector3d lambda_L = R_WL_.transpose() * Eigen::Map<const Eigen::Vector3d>(lambda + 3 * k);
    const int finger = targets_[k].finger;
    const int n = fk_[k].size;
    ContractedFingertipHessian(fk_[k], model_, finger, lambda_L, H_chain_.topLeftCorner(n, n));
    const auto& chain = model_.fingers()[finger].chain;
    for (int c = 0; c < n; ++c) {
      const Joint& jc = model_.joints()[chain[c]];
      const int xc = x_of_var_[jc.variable];
      for (int d = 0; d < n; ++d) {
        const Joint& jd = model_.joints()[chain[d]];
        const int xd = x_of_var_[jd.variable];
        if (xc < xd) continue;  // lower triangle; equal variables take both (c, d) and (d, c)
        values[hess_index_(xc, xd)] += jc.multiplier * jd.multiplier * H_chain_(c, d);
      }
    }
  }
}

}  // namespace grasp
