#include "interior_point_solver.h"

#include <Eigen/Cholesky>
#include <Eigen/QR>
#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

namespace grasp {
namespace {

// Ipopt's defaults for the barrier update and the fraction-to-boundary rule (Wächter & Biegler
// 2006), which suit this problem as they are.
constexpr double kMuDecrease = 0.2;     // κ_μ
constexpr double kMuSuperlinear = 1.5;  // θ_μ
constexpr double kBarrierTolFactor = 10.0;
constexpr double kTauMin = 0.99;
constexpr double kArmijo = 1e-4;
constexpr double kContactTol = 1e-11;  // m: the planner's polish takes what is left
constexpr int kMaxBacktracks = 40;

// The problem in dense form at one point, with every buffer sized once per solve.
class DenseProblem {
 public:
  explicit DenseProblem(GraspProblem& problem)
      : p_(problem),
        n(problem.num_x()),
        me(problem.num_equalities()),
        mi(problem.num_g() - me),
        jac_rows_(problem.nnz_jacobian()),
        jac_cols_(problem.nnz_jacobian()),
        jac_values_(problem.nnz_jacobian()),
        hess_rows_(problem.nnz_hessian()),
        hess_cols_(problem.nnz_hessian()),
        hess_values_(problem.nnz_hessian()),
        lambda_(problem.num_g(), 0.0),
        g_(problem.num_g()) {
    p_.JacobianStructure(jac_rows_.data(), jac_cols_.data());
    p_.HessianStructure(hess_rows_.data(), hess_cols_.data());
  }

  // c (me) and the dexterity slacks s = 1 − (t ± s_j) (mi).
  void Values(const Eigen::VectorXd& x, Eigen::VectorXd& c, Eigen::VectorXd& s) {
    p_.Constraints(x.data(), g_.data());
    for (int r = 0; r < me; ++r) c[r] = g_[r];
    for (int r = 0; r < mi; ++r) s[r] = 1.0 - g_[me + r];
  }

  // J = ∂c/∂x (me × n) and, when asked, A = ∂(linear rows)/∂x (mi × n, constant: once per solve).
  void Jacobians(const Eigen::VectorXd& x, Eigen::MatrixXd& J, Eigen::MatrixXd* A = nullptr) {
    p_.JacobianValues(x.data(), jac_values_.data());
    J.setZero();
    if (A != nullptr) A->setZero();
    for (size_t e = 0; e < jac_rows_.size(); ++e) {
      if (jac_rows_[e] < me)
        J(jac_rows_[e], jac_cols_[e]) += jac_values_[e];
      else if (A != nullptr)
        (*A)(jac_rows_[e] - me, jac_cols_[e]) += jac_values_[e];
    }
  }

  // W = Σ λ_r ∇²c_r (the objective and the dexterity rows are linear).
  void Hessian(const Eigen::VectorXd& x, const Eigen::VectorXd& lambda, Eigen::MatrixXd& W) {
    for (int r = 0; r < me; ++r) lambda_[r] = lambda[r];
    p_.HessianValues(x.data(), lambda_.data(), hess_values_.data());
    W.setZero();
    for (size_t e = 0; e < hess_rows_.size(); ++e) {
      W(hess_rows_[e], hess_cols_[e]) += hess_values_[e];
      if (hess_rows_[e] != hess_cols_[e]) W(hess_cols_[e], hess_rows_[e]) += hess_values_[e];
    }
  }

 private:
  GraspProblem& p_;

 public:
  const int n, me, mi;

 private:
  std::vector<int> jac_rows_, jac_cols_;
  std::vector<double> jac_values_;
  std::vector<int> hess_rows_, hess_cols_;
  std::vector<double> hess_values_;
  std::vector<double> lambda_, g_;
};

// The linear rows: the dexterity rows t ± s_j(q) ≤ 1 (coefficient a[i] on x[col[i]] and 1 on t)
// and the step rows ±(q_v − q_ref,v)/b ≤ 1 (no t).
struct LinearRows {
  std::vector<int> col;
  Eigen::VectorXd a, tc;  // coefficient on x[col[i]], on t
  int t = 0;

  LinearRows(const Eigen::MatrixXd& A, int t_index) : col(A.rows(), 0), a(A.rows()), tc(A.rows()), t(t_index) {
    for (Eigen::Index i = 0; i < A.rows(); ++i) {
      tc[i] = A(i, t_index);
      for (Eigen::Index k = 0; k < A.cols(); ++k) {
        if (k != t_index && A(i, k) != 0.0) {
          col[i] = static_cast<int>(k);
          a[i] = A(i, k);
        }
      }
    }
  }
  // out = A·v
  void Apply(const Eigen::VectorXd& v, Eigen::VectorXd& out) const {
    for (Eigen::Index i = 0; i < a.size(); ++i) out[i] = a[i] * v[col[i]] + tc[i] * v[t];
  }
  // out += Aᵀ·w
  void AddTransposed(const Eigen::VectorXd& w, Eigen::VectorXd& out) const {
    for (Eigen::Index i = 0; i < a.size(); ++i) {
      out[col[i]] += a[i] * w[i];
      out[t] += tc[i] * w[i];
    }
  }
  // H += Aᵀ·diag(d)·A
  void AddGram(const Eigen::VectorXd& d, Eigen::MatrixXd& H) const {
    for (Eigen::Index i = 0; i < a.size(); ++i) {
      H(col[i], col[i]) += d[i] * a[i] * a[i];
      H(col[i], t) += d[i] * a[i] * tc[i];
      H(t, col[i]) += d[i] * a[i] * tc[i];
      H(t, t) += d[i] * tc[i];
    }
  }
};

// Largest α ≤ 1 with v + α·sign·dv ≥ (1 − τ)·v, for v > 0.
double FractionToBoundary(const Eigen::VectorXd& v, const Eigen::VectorXd& dv, double tau, double sign = 1.0) {
  double alpha = 1.0;
  for (Eigen::Index i = 0; i < v.size(); ++i) {
    const double d = sign * dv[i];
    if (d < 0.0) alpha = std::min(alpha, -tau * v[i] / d);
  }
  return alpha;
}

}  // namespace

SolveOutcome SolveWithInteriorPoint(GraspProblem& problem, const PalmPoint& start, const SolveLimits& limits,
                                    const InteriorPointOptions& options, const InteriorPointState* resume,
                                    InteriorPointState* state) {
  if (state != nullptr) state->valid = false;
  SolveOutcome out;
  out.x = start;
  out.termination = limits.Check();
  if (out.termination != Termination::kConverged) return out;

  DenseProblem dp(problem);
  const int n = dp.n, me = dp.me, mi = dp.mi, nz = n - me;
  const int t_index = n - 1;
  if (nz < 1) {  // no freedom: the contact fit's case (planner.cc)
    out.termination = Termination::kSolverFailure;
    return out;
  }

  Eigen::VectorXd x(n), c(me), s(mi), z(mi), lambda = Eigen::VectorXd::Zero(me);
  Eigen::MatrixXd J(me, n), A(mi, n), W(n, n), H(n, n), Q(n, n), M(nz, nz), M_shifted(nz, nz), HZ(n, nz);
  Eigen::HouseholderQR<Eigen::MatrixXd> qr(n, me);
  Eigen::LLT<Eigen::MatrixXd> llt(nz);
  Eigen::VectorXd grad_f = Eigen::VectorXd::Zero(n), g_b(n), dx(n), dy(me), lambda_plus(me), dz(mi), Ad(mi), Ad_soc(mi), sigma(mi), mu_over_s(mi), dy_soc(me),
      grad_L(n), x_trial(n), c_trial(me), s_trial(mi), rhs(nz), tmp(n), dx_soc(n);
  grad_f[t_index] = -1.0;

  problem.Pack(start, x.data());
  dp.Jacobians(x, J, &A);
  const LinearRows rows(A, t_index);
  dp.Values(x, c, s);
  double mu = options.initial_mu;
  bool have_lambda = false;
  if (resume != nullptr && resume->valid && (s.array() > 0.0).all()) {
    mu = resume->mu;
    z = resume->z;
    lambda = resume->lambda;
    have_lambda = true;
  } else {
    // Strictly inside the dexterity rows: each has +1 on t, so lowering t raises its slack. (The
    // step rows do not involve t: the caller starts inside them.)
    double min_dexterity_slack = std::numeric_limits<double>::infinity();
    for (int i = 0; i < mi; ++i) {
      if (rows.tc[i] != 0.0) {
        min_dexterity_slack = std::min(min_dexterity_slack, s[i]);
      } else if (!(s[i] > 0.0)) {
        out.termination = Termination::kSolverFailure;  // outside a step row: not a start it can take
        return out;
      }
    }
    const double shift = min_dexterity_slack - options.initial_slack;
    x[t_index] += shift;
    for (int i = 0; i < mi; ++i) s[i] -= rows.tc[i] * shift;
    z = mu * s.cwiseInverse();
  }

  double delta_last = 0.0;
  double nu = 1.0;  // ℓ1 penalty on the contact residual in the merit function

  const auto merit = [&](const Eigen::VectorXd& xv, const Eigen::VectorXd& cv, const Eigen::VectorXd& sv) {
    return -xv[t_index] - mu * sv.array().log().sum() + nu * cv.lpNorm<1>();
  };

  for (;;) {
    out.termination = limits.Check();
    if (out.termination != Termination::kConverged) break;
    dp.Jacobians(x, J);
    qr.compute(J.transpose());
    const auto R = qr.matrixQR().topLeftCorner(me, me);
    const double r_max = R.diagonal().cwiseAbs().maxCoeff();
    if (!(R.diagonal().cwiseAbs().minCoeff() > 1e-12 * std::max(1.0, r_max))) {  // J rank deficient
      out.termination = Termination::kSolverFailure;
      break;
    }
    Q.setIdentity();
    Q.applyOnTheLeft(qr.householderQ());
    const auto Y = Q.leftCols(me);
    const auto Z = Q.rightCols(nz);
    const auto Rt = R.transpose().triangularView<Eigen::Lower>();
    const auto Ru = R.triangularView<Eigen::Upper>();
    if (!have_lambda) {  // least-squares multipliers at the start
      tmp = grad_f;
      rows.AddTransposed(z, tmp);
      lambda.noalias() = -(Y.transpose() * tmp);
      Ru.solveInPlace(lambda);
      have_lambda = true;
    }

    // KKT error, scaled as Ipopt scales it.
    grad_L = grad_f;
    grad_L.noalias() += J.transpose() * lambda;
    rows.AddTransposed(z, grad_L);
    const double s_d = std::max(100.0, (lambda.lpNorm<1>() + z.lpNorm<1>()) / (me + mi)) / 100.0;
    const double s_c = std::max(100.0, z.lpNorm<1>() / mi) / 100.0;
    const double dual = grad_L.lpNorm<Eigen::Infinity>() / s_d;
    const double primal = c.lpNorm<Eigen::Infinity>();
    const auto kkt_error = [&](double m) {
      return std::max(dual, ((s.array() * z.array()) - m).abs().maxCoeff() / s_c);
    };
    if (kkt_error(0.0) <= options.tolerance && primal <= kContactTol) {
      out.converged = true;
      break;
    }
    if (out.iterations >= limits.max_iterations) {
      out.termination = Termination::kIterationLimit;
      break;
    }
    while (mu > options.tolerance / 10.0 && kkt_error(mu) <= kBarrierTolFactor * mu &&
           primal <= std::max(kContactTol, kBarrierTolFactor * mu * 1e-3)) {
      mu = std::max(options.tolerance / 10.0, std::min(kMuDecrease * mu, std::pow(mu, kMuSuperlinear)));
    }
    if (mu <= options.stop_mu) {
      if (state != nullptr) {
        state->z = z;
        state->lambda = lambda;
        state->mu = mu;
        state->valid = true;
      }
      break;
    }
    ++out.iterations;

    // Newton step in the null space of J: dx = Y·dy + Z·dz_n.
    dp.Hessian(x, lambda, W);
    sigma = z.cwiseQuotient(s);
    mu_over_s = mu * s.cwiseInverse();
    H = W;
    rows.AddGram(sigma, H);
    g_b = grad_f;
    rows.AddTransposed(mu_over_s, g_b);
    dy = -c;
    Rt.solveInPlace(dy);
    dx.noalias() = Y * dy;
    tmp.noalias() = g_b + H * dx;
    rhs.noalias() = -(Z.transpose() * tmp);
    HZ.noalias() = H.lazyProduct(Z);
    M.noalias() = Z.transpose().lazyProduct(HZ);
    // Shift until the reduced Hessian is positive definite (the problem is not convex).
    double delta = delta_last > 0.0 ? std::max(1e-20, delta_last / 3.0) : 0.0;
    for (;;) {
      M_shifted = M;
      M_shifted.diagonal().array() += delta;
      llt.compute(M_shifted);
      if (llt.info() == Eigen::Success) break;
      delta = delta == 0.0 ? 1e-4 : 8.0 * delta;
      if (delta > 1e30) break;
    }
    if (llt.info() != Eigen::Success) {
      out.termination = Termination::kSolverFailure;
      break;
    }
    delta_last = delta;
    dx.noalias() += Z * llt.solve(rhs);
    tmp.noalias() = g_b + H * dx + delta * dx;
    lambda_plus.noalias() = -(Y.transpose() * tmp);
    Ru.solveInPlace(lambda_plus);
    rows.Apply(dx, Ad);
    dz = mu_over_s - z + sigma.cwiseProduct(Ad);

    const double tau = std::max(kTauMin, 1.0 - mu);
    const double alpha_max = FractionToBoundary(s, Ad, tau, -1.0);
    const double alpha_z = FractionToBoundary(z, dz, tau);

    // ℓ1 merit: ν large enough that dx descends (Nocedal & Wright (18.36)).
    const double c1 = c.lpNorm<1>();
    const double gdx = g_b.dot(dx);
    const double curvature = dx.dot(H * dx);
    // Recomputed every iteration (not only raised): one bad start point must not leave a huge ν
    // that then allows only tiny steps.
    if (c1 > 0.0) nu = std::max(1.0, (gdx + std::max(0.0, 0.5 * curvature)) / (0.9 * c1));
    const double phi = merit(x, c, s);
    const double slope = gdx - nu * c1;

    double alpha = alpha_max;
    bool accepted = false;
    for (int k = 0; k < kMaxBacktracks && !accepted; ++k) {
      x_trial = x + alpha * dx;
      dp.Values(x_trial, c_trial, s_trial);
      if ((s_trial.array() > 0.0).all() &&
          merit(x_trial, c_trial, s_trial) <= phi + kArmijo * alpha * std::min(slope, 0.0)) {
        accepted = true;
        break;
      }
      if (k == 0 && alpha == 1.0) {
        // Second-order correction: pull the contact residual of the full step back (Maratos).
        dy_soc = -c_trial;
        Rt.solveInPlace(dy_soc);
        dx_soc.noalias() = dx + Y * dy_soc;
        rows.Apply(dx_soc, Ad_soc);
        const double alpha_soc = FractionToBoundary(s, Ad_soc, tau, -1.0);
        if (alpha_soc == 1.0) {
          x_trial = x + dx_soc;
          dp.Values(x_trial, c_trial, s_trial);
          if ((s_trial.array() > 0.0).all() && merit(x_trial, c_trial, s_trial) <= phi + kArmijo * slope) {
            accepted = true;
            break;
          }
        }
      }
      alpha *= 0.5;
    }
    if (!accepted) {  // no step the merit function accepts
      out.termination = Termination::kSolverFailure;
      break;
    }
    x = x_trial;
    c = c_trial;
    s = s_trial;
    lambda += alpha * (lambda_plus - lambda);
    z += alpha_z * dz;
    // Keep z within a factor of the barrier's own multipliers μ/s (Ipopt's κ_Σ safeguard).
    for (int i = 0; i < mi; ++i) z[i] = std::clamp(z[i], mu / (1e10 * s[i]), 1e10 * mu / s[i]);
  }
  problem.Unpack(x.data(), out.x);
  return out;
}

}  // namespace grasp
