#include "slsqp_solver.h"

#include <algorithm>
#include <nlopt.hpp>
#include <optional>
#include <vector>

#include "nlopt_driver.h"

namespace grasp {
namespace {

// Constraint values and their dense Jacobian at the last x asked for: SLSQP asks for the equality
// and the inequality parts at the same point, one after the other.
class Evaluator {
 public:
  explicit Evaluator(GraspProblem& problem)
      : problem_(problem),
        n_(problem.num_x()),
        m_eq_(problem.num_equalities()),
        rows_(problem.nnz_jacobian()),
        cols_(problem.nnz_jacobian()),
        values_(problem.nnz_jacobian()),
        g_(problem.num_g()),
        J_(static_cast<size_t>(problem.num_g()) * problem.num_x()) {
    problem_.JacobianStructure(rows_.data(), cols_.data());
  }

  void At(const double* x, bool with_jacobian) {
    const bool same = !x_.empty() && std::equal(x_.begin(), x_.end(), x);
    if (!same) {
      x_.assign(x, x + n_);
      problem_.Constraints(x, g_.data());
      have_jacobian_ = false;
    }
    if (with_jacobian && !have_jacobian_) {
      problem_.JacobianValues(x, values_.data());
      std::fill(J_.begin(), J_.end(), 0.0);
      AddTriplets(rows_, cols_, values_.data(), 0,
                  Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
                      J_.data(), static_cast<Eigen::Index>(g_.size()), n_));
      have_jacobian_ = true;
    }
  }

  // Rows [first, first + m) of g − offset, and of J into grad (m × n, row-major).
  void Copy(int first, unsigned m, double offset, double* result, double* grad) const {
    for (unsigned i = 0; i < m; ++i) result[i] = g_[first + i] - offset;
    if (grad != nullptr) std::copy_n(J_.begin() + static_cast<std::ptrdiff_t>(first) * n_, m * n_, grad);
  }

  static void Equalities(unsigned m, double* result, unsigned, const double* x, double* grad, void* data) {
    auto* e = static_cast<Evaluator*>(data);
    e->At(x, grad != nullptr);
    e->Copy(0, m, 0.0, result, grad);
  }
  static void Inequalities(unsigned m, double* result, unsigned, const double* x, double* grad, void* data) {
    auto* e = static_cast<Evaluator*>(data);
    e->At(x, grad != nullptr);
    e->Copy(e->m_eq_, m, 1.0, result, grad);  // t ± s ≤ 1
  }
  // minimise −t; also the place to poll the stop conditions.
  static double Objective(unsigned n, const double* x, double* grad, void* data) {
    static_cast<Evaluator*>(data)->stop->Poll();
    if (grad != nullptr) {
      std::fill(grad, grad + n, 0.0);
      grad[n - 1] = -1.0;
    }
    return -x[n - 1];
  }

  NloptStop* stop = nullptr;
  [[nodiscard]] int m_eq() const { return m_eq_; }

 private:
  GraspProblem& problem_;
  const int n_, m_eq_;
  std::vector<int> rows_, cols_;
  std::vector<double> values_, g_, J_, x_;
  bool have_jacobian_ = false;
};

}  // namespace

SolveOutcome SolveWithSlsqp(GraspProblem& problem, const PalmPoint& start, const SolveLimits& limits) {
  if (std::optional<SolveOutcome> stopped = StoppedBeforeStart(start, limits)) return *stopped;

  const unsigned n = static_cast<unsigned>(problem.num_x());
  Evaluator evaluator(problem);
  nlopt::opt opt(nlopt::LD_SLSQP, n);
  NloptStop stop(opt, limits);
  evaluator.stop = &stop;
  opt.set_min_objective(&Evaluator::Objective, &evaluator);
  opt.add_equality_mconstraint(&Evaluator::Equalities, &evaluator,
                               std::vector<double>(evaluator.m_eq(), 1e-10));
  opt.add_inequality_mconstraint(&Evaluator::Inequalities, &evaluator,
                                 std::vector<double>(problem.num_g() - evaluator.m_eq(), 1e-10));
  opt.set_xtol_rel(1e-12);
  opt.set_ftol_abs(1e-13);
  opt.set_maxeval(std::max(10, limits.max_iterations));

  std::vector<double> x(n);
  problem.Pack(start, x.data());
  const NloptRun run = RunNlopt(opt, x, stop);
  SolveOutcome out;
  out.x = start;
  problem.Unpack(x.data(), out.x);
  out.iterations = opt.get_numevals();
  out.converged = run.converged;
  out.termination = run.termination;
  return out;
}

}  // namespace grasp
