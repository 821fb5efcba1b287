#include "interior_point_solver.h"

#include <Eigen/Cholesky>
#include <Eigen/QR>
#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <vector>

namespace grasp {

bool FullRowRank(const Eigen::ColPivHouseholderQR<Eigen::MatrixXd>& qr_of_Jt, int me) {
  if (me == 0) return true;
  const auto R = qr_of_Jt.matrixQR().topLeftCorner(me, me);
  return std::abs(R(me - 1, me - 1)) > 1e-12 * std::max(1.0, std::abs(R(0, 0)));
}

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
// A start is given up (a solver failure) when for kStallIterations iterations its equality rows'
// error has stayed above kStallFloor without falling below kStallDecrease of what it was, and t has
// not risen by kStallGain either: a local infeasibility, most often a link pressed against the
// object with its slack at zero, where the iterate stays put until the iteration limit or a failed
// line search. On the paper scenario with its sphere, the 13 of 16 starts that end without an
// answer now end sooner: the plan takes 515 iterations instead of 1,413. Only with object rows: without them a start may leave the contacts
// for several iterations and come back (a tight orientation bound does), and was never seen stuck.
constexpr int kStallIterations = 15;
constexpr double kStallDecrease = 0.99;
constexpr double kStallGain = 1e-3;
constexpr double kStallFloor = 1e-6;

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
    AddTriplets(jac_rows_, jac_cols_, jac_values_.data(), 0, J);
    if (A == nullptr) return;
    A->setZero();
    AddTriplets(jac_rows_, jac_cols_, jac_values_.data(), me, *A);
  }

  // W = Σ λ_r ∇²c_r (the objective and the dexterity rows are linear).
  void Hessian(const Eigen::VectorXd& x, const Eigen::VectorXd& lambda, Eigen::MatrixXd& W) {
    for (int r = 0; r < me; ++r) lambda_[r] = lambda[r];
    p_.HessianValues(x.data(), lambda_.data(), hess_values_.data());
    W.setZero();
    AddTriplets(hess_rows_, hess_cols_, hess_values_.data(), 0, W, true);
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

// One interior-point solve (see SolveWithInteriorPoint), its iterate and every buffer sized once.
// Each iteration: Factorize (J and its QR), Finished (the KKT test, the limits, the barrier
// update), NewtonStep (the null-space Newton step), LineSearch (ℓ1 merit with a second-order
// correction), Accept.
class InteriorPointSolve {
 public:
  InteriorPointSolve(GraspProblem& problem, const SolveLimits& limits, const InteriorPointOptions& options)
      : problem_(problem),
        limits_(limits),
        options_(options),
        dp_(problem),
        n_(dp_.n),
        me_(dp_.me),
        mi_(dp_.mi),
        nz_(n_ - me_),
        t_(n_ - 1),
        stall_test_(problem.num_object_rows() > 0) {}

  SolveOutcome Run(const PalmPoint& start, const InteriorPointState* resume, InteriorPointState* state) {
    SolveOutcome out;
    out.x = start;
    if (nz_ < 1) {  // no freedom: the contact fit's case (planner.cc)
      out.termination = Termination::kSolverFailure;
      return out;
    }
    Allocate();
    if (!Begin(start, resume)) {
      out.termination = Termination::kSolverFailure;
      return out;
    }
    for (;;) {
      if (const std::optional<Termination> stop = limits_.Check()) {
        out.termination = *stop;
        break;
      }
      if (!Factorize()) {
        out.termination = Termination::kSolverFailure;
        break;
      }
      if (Finished(out, state)) break;
      if (stall_test_ && Stalled(out.iterations)) {
        out.termination = Termination::kSolverFailure;
        break;
      }
      ++out.iterations;
      if (!NewtonStep() || !LineSearch()) {
        out.termination = Termination::kSolverFailure;
        break;
      }
      Accept();
    }
    problem_.Unpack(x_.data(), out.x);
    return out;
  }

 private:
  void Allocate() {
    x_.resize(n_);
    c_.resize(me_);
    s_.resize(mi_);
    z_.resize(mi_);
    lambda_ = Eigen::VectorXd::Zero(me_);
    J_.resize(me_, n_);
    A_.resize(mi_, n_);
    W_.resize(n_, n_);
    H_.resize(n_, n_);
    Q_.resize(n_, n_);
    M_.resize(nz_, nz_);
    M_shifted_.resize(nz_, nz_);
    HZ_.resize(n_, nz_);
    qr_ = Eigen::ColPivHouseholderQR<Eigen::MatrixXd>(n_, me_);
    pivoted_.resize(me_);
    q_work_.resize(n_);
    llt_ = Eigen::LLT<Eigen::MatrixXd>(nz_);
    grad_f_ = Eigen::VectorXd::Zero(n_);
    grad_f_[t_] = -1.0;
    for (Eigen::VectorXd* v : {&g_b_, &dx_, &grad_L_, &x_trial_, &tmp_, &dx_soc_}) v->resize(n_);
    for (Eigen::VectorXd* v : {&dy_, &lambda_plus_, &dy_soc_, &c_trial_}) v->resize(me_);
    for (Eigen::VectorXd* v : {&dz_, &Ad_, &Ad_soc_, &sigma_, &mu_over_s_, &s_trial_}) v->resize(mi_);
    rhs_.resize(nz_);
    step_z_.resize(nz_);
  }

  // The start point, its slacks and multipliers: resumed from a coarse solve, or strictly inside
  // the dexterity rows (each has +1 on t, so lowering t raises its slack; the step rows do not
  // involve t: the caller starts inside them). False: a start outside a step row.
  bool Begin(const PalmPoint& start, const InteriorPointState* resume) {
    problem_.Pack(start, x_.data());
    dp_.Jacobians(x_, J_, &A_);
    rows_.emplace(A_, t_);
    dp_.Values(x_, c_, s_);
    mu_ = options_.initial_mu;
    if (resume != nullptr && resume->valid && (s_.array() > 0.0).all()) {
      mu_ = resume->mu;
      z_ = resume->z;
      lambda_ = resume->lambda;
      have_lambda_ = true;
      return true;
    }
    double min_dexterity_slack = std::numeric_limits<double>::infinity();
    for (int i = 0; i < mi_; ++i) {
      if (rows_->tc[i] != 0.0) {
        min_dexterity_slack = std::min(min_dexterity_slack, s_[i]);
      } else if (!(s_[i] > 0.0)) {
        return false;
      }
    }
    const double shift = min_dexterity_slack - options_.initial_slack;
    x_[t_] += shift;
    for (int i = 0; i < mi_; ++i) s_[i] -= rows_->tc[i] * shift;
    z_ = mu_ * s_.cwiseInverse();
    return true;
  }

  // J at x and the column-pivoted QR of Jᵀ (Jᵀ·P = Q·R; Y, Z: range and null space); false when
  // J is rank deficient (FullRowRank). The first time without multipliers, their least-squares
  // values.
  bool Factorize() {
    dp_.Jacobians(x_, J_);
    qr_.compute(J_.transpose());
    if (!FullRowRank(qr_, me_)) return false;
    // Q from the reflectors applied to the identity's shrinking corners (Eigen's evalTo: the
    // zeros are never touched), into buffers sized once.
    qr_.householderQ().evalTo(Q_, q_work_);
    if (!have_lambda_) {
      tmp_ = grad_f_;
      rows_->AddTransposed(z_, tmp_);
      SolveMultipliers(tmp_, lambda_);
      have_lambda_ = true;
    }
    return true;
  }

  // λ minimising ‖g + Jᵀλ‖: R·(Pᵀλ) = −Yᵀg.
  void SolveMultipliers(const Eigen::VectorXd& g, Eigen::VectorXd& lambda) {
    pivoted_.noalias() = -(Q_.leftCols(me_).transpose() * g);
    qr_.matrixQR().topLeftCorner(me_, me_).triangularView<Eigen::Upper>().solveInPlace(pivoted_);
    lambda.noalias() = qr_.colsPermutation() * pivoted_;
  }

  // dy with J·Y·dy = −c: J·Y = P·Rᵀ, so Rᵀ·dy = −Pᵀc.
  void SolveRangeStep(const Eigen::VectorXd& c, Eigen::VectorXd& dy) {
    dy.noalias() = -(qr_.colsPermutation().transpose() * c);
    qr_.matrixQR().topLeftCorner(me_, me_).transpose().triangularView<Eigen::Lower>().solveInPlace(dy);
  }

  // True when the solve ends here: converged (the KKT error, scaled as Ipopt scales it), at the
  // iteration limit, or down to stop_mu (a coarse solve: its state recorded). Else lowers μ while
  // the barrier problem is solved well enough.
  bool Finished(SolveOutcome& out, InteriorPointState* state) {
    grad_L_ = grad_f_;
    grad_L_.noalias() += J_.transpose() * lambda_;
    rows_->AddTransposed(z_, grad_L_);
    const double s_d = std::max(100.0, (lambda_.lpNorm<1>() + z_.lpNorm<1>()) / (me_ + mi_)) / 100.0;
    const double s_c = std::max(100.0, z_.lpNorm<1>() / mi_) / 100.0;
    const double dual = grad_L_.lpNorm<Eigen::Infinity>() / s_d;
    const double primal = c_.lpNorm<Eigen::Infinity>();
    const auto kkt_error = [&](double m) {
      return std::max(dual, ((s_.array() * z_.array()) - m).abs().maxCoeff() / s_c);
    };
    if (kkt_error(0.0) <= options_.tolerance && primal <= kContactTol) {
      out.converged = true;
      return true;
    }
    if (out.iterations >= limits_.max_iterations) {
      out.termination = Termination::kIterationLimit;
      return true;
    }
    while (mu_ > options_.tolerance / 10.0 && kkt_error(mu_) <= kBarrierTolFactor * mu_ &&
           primal <= std::max(kContactTol, kBarrierTolFactor * mu_ * 1e-3)) {
      mu_ = std::max(options_.tolerance / 10.0, std::min(kMuDecrease * mu_, std::pow(mu_, kMuSuperlinear)));
    }
    if (mu_ > options_.stop_mu) return false;
    out.paused = true;
    if (state != nullptr) {
      state->z = z_;
      state->lambda = lambda_;
      state->mu = mu_;
      state->valid = true;
    }
    return true;
  }

  // See kStallIterations. Called once per iteration, before it.
  bool Stalled(int iteration) {
    const double primal = c_.lpNorm<Eigen::Infinity>();
    if (iteration == 0 || !(primal > kStallFloor) || primal < kStallDecrease * anchor_primal_ ||
        x_[t_] > anchor_t_ + kStallGain) {
      anchor_primal_ = primal;
      anchor_t_ = x_[t_];
      anchor_at_ = iteration;
      return false;
    }
    return iteration - anchor_at_ >= kStallIterations;
  }

  // Newton step in the null space of J: dx = Y·dy + Z·dz_n, the reduced Hessian shifted until it
  // is positive definite (the problem is not convex); the new multipliers and dz. False when no
  // shift makes it so.
  bool NewtonStep() {
    const auto Y = Q_.leftCols(me_);
    const auto Z = Q_.rightCols(nz_);
    dp_.Hessian(x_, lambda_, W_);
    sigma_ = z_.cwiseQuotient(s_);
    mu_over_s_ = mu_ * s_.cwiseInverse();
    H_ = W_;
    rows_->AddGram(sigma_, H_);
    g_b_ = grad_f_;
    rows_->AddTransposed(mu_over_s_, g_b_);
    SolveRangeStep(c_, dy_);
    dx_.noalias() = Y * dy_;
    tmp_.noalias() = H_ * dx_;
    tmp_ += g_b_;
    rhs_.noalias() = -(Z.transpose() * tmp_);
    HZ_.noalias() = H_.lazyProduct(Z);
    M_.noalias() = Z.transpose().lazyProduct(HZ_);
    double delta = delta_last_ > 0.0 ? std::max(1e-20, delta_last_ / 3.0) : 0.0;
    for (;;) {
      M_shifted_ = M_;
      M_shifted_.diagonal().array() += delta;
      llt_.compute(M_shifted_);
      if (llt_.info() == Eigen::Success) break;
      delta = delta == 0.0 ? 1e-4 : 8.0 * delta;
      if (delta > 1e30) break;
    }
    if (llt_.info() != Eigen::Success) return false;
    delta_last_ = delta;
    step_z_ = rhs_;
    llt_.solveInPlace(step_z_);
    dx_.noalias() += Z * step_z_;
    tmp_.noalias() = H_ * dx_;
    tmp_ = g_b_ + tmp_ + delta * dx_;  // coefficient-wise: no aliasing
    SolveMultipliers(tmp_, lambda_plus_);
    rows_->Apply(dx_, Ad_);
    dz_ = mu_over_s_ - z_ + sigma_.cwiseProduct(Ad_);
    tau_ = std::max(kTauMin, 1.0 - mu_);
    alpha_z_ = FractionToBoundary(z_, dz_, tau_);
    return true;
  }

  [[nodiscard]] double Merit(const Eigen::VectorXd& x, const Eigen::VectorXd& c, const Eigen::VectorXd& s) const {
    return -x[t_] - mu_ * s.array().log().sum() + nu_ * c.lpNorm<1>();
  }

  // Backtracking on the ℓ1 merit function from the fraction-to-boundary step, with a second-order
  // correction of the full step; x_trial_ (c_trial_, s_trial_) and alpha_ hold the step taken.
  // False when no step is accepted.
  bool LineSearch() {
    // ν large enough that dx descends (Nocedal & Wright (18.36)), recomputed every iteration (not
    // only raised): one bad start point must not leave a huge ν that then allows only tiny steps.
    const double c1 = c_.lpNorm<1>();
    const double gdx = g_b_.dot(dx_);
    tmp_.noalias() = H_ * dx_;
    const double curvature = dx_.dot(tmp_);
    if (c1 > 0.0) nu_ = std::max(1.0, (gdx + std::max(0.0, 0.5 * curvature)) / (0.9 * c1));
    const double phi = Merit(x_, c_, s_);
    const double slope = gdx - nu_ * c1;
    alpha_ = FractionToBoundary(s_, Ad_, tau_, -1.0);
    for (int k = 0; k < kMaxBacktracks; ++k) {
      x_trial_ = x_ + alpha_ * dx_;
      dp_.Values(x_trial_, c_trial_, s_trial_);
      if ((s_trial_.array() > 0.0).all() &&
          Merit(x_trial_, c_trial_, s_trial_) <= phi + kArmijo * alpha_ * std::min(slope, 0.0))
        return true;
      if (k == 0 && alpha_ == 1.0 && SecondOrderCorrection(phi, slope)) return true;
      alpha_ *= 0.5;
    }
    return false;
  }

  // Pulls the contact residual of the full step back (Maratos); true when the corrected step is
  // accepted (in x_trial_).
  bool SecondOrderCorrection(double phi, double slope) {
    SolveRangeStep(c_trial_, dy_soc_);
    dx_soc_.noalias() = dx_ + Q_.leftCols(me_) * dy_soc_;
    rows_->Apply(dx_soc_, Ad_soc_);
    if (FractionToBoundary(s_, Ad_soc_, tau_, -1.0) != 1.0) return false;
    x_trial_ = x_ + dx_soc_;
    dp_.Values(x_trial_, c_trial_, s_trial_);
    return (s_trial_.array() > 0.0).all() && Merit(x_trial_, c_trial_, s_trial_) <= phi + kArmijo * slope;
  }

  void Accept() {
    x_ = x_trial_;
    c_ = c_trial_;
    s_ = s_trial_;
    lambda_ += alpha_ * (lambda_plus_ - lambda_);
    z_ += alpha_z_ * dz_;
    // Keep z within a factor of the barrier's own multipliers μ/s (Ipopt's κ_Σ safeguard).
    for (int i = 0; i < mi_; ++i) z_[i] = std::clamp(z_[i], mu_ / (1e10 * s_[i]), 1e10 * mu_ / s_[i]);
  }

  GraspProblem& problem_;
  const SolveLimits& limits_;
  const InteriorPointOptions& options_;
  DenseProblem dp_;
  const int n_, me_, mi_, nz_, t_;  // sizes; t_ the index of t in x
  const bool stall_test_;           // see kStallIterations
  std::optional<LinearRows> rows_;
  Eigen::VectorXd x_, c_, s_, z_, lambda_;
  double mu_ = 0.0, nu_ = 1.0;  // barrier parameter; ℓ1 penalty on the contact residual in the merit
  double delta_last_ = 0.0, tau_ = 0.0, alpha_ = 0.0, alpha_z_ = 0.0;
  bool have_lambda_ = false;
  double anchor_primal_ = 0.0, anchor_t_ = 0.0;  // see Stalled: the last iteration that progressed
  int anchor_at_ = 0;
  Eigen::MatrixXd J_, A_, W_, H_, Q_, M_, M_shifted_, HZ_;
  Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr_;
  Eigen::VectorXd pivoted_;  // multipliers in R's (pivoted) order
  Eigen::VectorXd q_work_;   // evalTo's workspace
  Eigen::LLT<Eigen::MatrixXd> llt_;
  Eigen::VectorXd grad_f_, g_b_, dx_, dy_, lambda_plus_, dz_, Ad_, Ad_soc_, sigma_, mu_over_s_, dy_soc_, grad_L_,
      x_trial_, c_trial_, s_trial_, rhs_, step_z_, tmp_, dx_soc_;
};

}  // namespace

SolveOutcome SolveWithInteriorPoint(GraspProblem& problem, const PalmPoint& start, const SolveLimits& limits,
                                    const InteriorPointOptions& options, const InteriorPointState* resume,
                                    InteriorPointState* state) {
  if (state != nullptr) state->valid = false;
  if (std::optional<SolveOutcome> stopped = StoppedBeforeStart(start, limits)) return *stopped;
  return InteriorPointSolve(problem, limits, options).Run(start, resume, state);
}

}  // namespace grasp
