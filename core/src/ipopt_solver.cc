#include "ipopt_solver.h"

#include <IpIpoptApplication.hpp>
#include <IpTNLP.hpp>
#include <algorithm>
#include <cmath>
#include <mutex>
#include <optional>
#include <sstream>
#include <thread>

#include "check.h"

namespace grasp {
namespace {

constexpr double kInfinity = 2e19;  // beyond Ipopt's nlp_{lower,upper}_bound_inf

bool AllFinite(const Ipopt::Number* values, Ipopt::Index n) {
  return std::all_of(values, values + n, [](Ipopt::Number v) { return std::isfinite(v); });
}

class GraspTnlp final : public Ipopt::TNLP {
 public:
  GraspTnlp(GraspProblem& problem, const PalmPoint& start, const SolveLimits& limits)
      : problem_(problem), start_(start), limits_(limits) {}

  bool get_nlp_info(Ipopt::Index& n, Ipopt::Index& m, Ipopt::Index& nnz_jac_g, Ipopt::Index& nnz_h_lag,
                    IndexStyleEnum& index_style) override {
    n = problem_.num_x();
    m = problem_.num_g();
    nnz_jac_g = problem_.nnz_jacobian();
    nnz_h_lag = problem_.nnz_hessian();
    index_style = C_STYLE;
    return true;
  }

  bool get_bounds_info(Ipopt::Index n, Ipopt::Number* x_l, Ipopt::Number* x_u, Ipopt::Index,
                       Ipopt::Number* g_l, Ipopt::Number* g_u) override {
    std::fill(x_l, x_l + n, -kInfinity);
    std::fill(x_u, x_u + n, kInfinity);
    problem_.ConstraintBounds(g_l, g_u, kInfinity);
    return true;
  }

  bool get_starting_point(Ipopt::Index, bool init_x, Ipopt::Number* x, bool init_z, Ipopt::Number*,
                          Ipopt::Number*, Ipopt::Index, bool init_lambda, Ipopt::Number*) override {
    if (!init_x || init_z || init_lambda) return false;
    problem_.Pack(start_, x);
    return true;
  }

  bool eval_f(Ipopt::Index n, const Ipopt::Number* x, bool, Ipopt::Number& obj_value) override {
    obj_value = -x[n - 1];
    return true;
  }

  bool eval_grad_f(Ipopt::Index n, const Ipopt::Number*, bool, Ipopt::Number* grad_f) override {
    std::fill(grad_f, grad_f + n, 0.0);
    grad_f[n - 1] = -1.0;
    return true;
  }

  // A non-finite value is reported as an evaluation error (Ipopt then steps back) and never reaches
  // MUMPS, whose factorisation corrupts memory on one.
  bool eval_g(Ipopt::Index, const Ipopt::Number* x, bool, Ipopt::Index m, Ipopt::Number* g) override {
    problem_.Constraints(x, g);
    return AllFinite(g, m);
  }

  bool eval_jac_g(Ipopt::Index, const Ipopt::Number* x, bool, Ipopt::Index, Ipopt::Index, Ipopt::Index* iRow,
                  Ipopt::Index* jCol, Ipopt::Number* values) override {
    if (values == nullptr) {
      problem_.JacobianStructure(iRow, jCol);
    } else {
      problem_.JacobianValues(x, values);
      return AllFinite(values, problem_.nnz_jacobian());
    }
    return true;
  }

  bool eval_h(Ipopt::Index, const Ipopt::Number* x, bool, Ipopt::Number, Ipopt::Index,
              const Ipopt::Number* lambda, bool, Ipopt::Index, Ipopt::Index* iRow, Ipopt::Index* jCol,
              Ipopt::Number* values) override {
    if (values == nullptr) {
      problem_.HessianStructure(iRow, jCol);
    } else {
      problem_.HessianValues(x, lambda, values);
      return AllFinite(values, problem_.nnz_hessian());
    }
    return true;
  }

  bool intermediate_callback(Ipopt::AlgorithmMode, Ipopt::Index iter, Ipopt::Number, Ipopt::Number,
                             Ipopt::Number, Ipopt::Number, Ipopt::Number, Ipopt::Number, Ipopt::Number,
                             Ipopt::Number, Ipopt::Index, const Ipopt::IpoptData*,
                             Ipopt::IpoptCalculatedQuantities*) override {
    outcome_.iterations = iter;
    stopped_by_ = limits_.Check();
    return !stopped_by_;
  }

  void finalize_solution(Ipopt::SolverReturn status, Ipopt::Index, const Ipopt::Number* x,
                         const Ipopt::Number*, const Ipopt::Number*, Ipopt::Index, const Ipopt::Number*,
                         const Ipopt::Number*, Ipopt::Number, const Ipopt::IpoptData*,
                         Ipopt::IpoptCalculatedQuantities*) override {
    problem_.Unpack(x, outcome_.x);
    outcome_.converged = status == Ipopt::SUCCESS || status == Ipopt::STOP_AT_ACCEPTABLE_POINT;
    switch (status) {
      case Ipopt::USER_REQUESTED_STOP:
        outcome_.termination = stopped_by_.value_or(Termination::kSolverFailure);
        break;
      case Ipopt::CPUTIME_EXCEEDED:
        outcome_.termination = Termination::kTimeBudget;
        break;
      case Ipopt::MAXITER_EXCEEDED:
        outcome_.termination = Termination::kIterationLimit;
        break;
      case Ipopt::SUCCESS:
      case Ipopt::STOP_AT_ACCEPTABLE_POINT:
        outcome_.termination = Termination::kConverged;
        break;
      default:  // restoration or step failures, local infeasibility, diverging iterates, errors
        outcome_.termination = Termination::kSolverFailure;
        break;
    }
    finalized_ = true;
  }

  [[nodiscard]] const SolveOutcome& outcome() const { return outcome_; }
  [[nodiscard]] bool finalized() const { return finalized_; }

 private:
  GraspProblem& problem_;
  const PalmPoint& start_;
  const SolveLimits& limits_;
  SolveOutcome outcome_;
  std::optional<Termination> stopped_by_;  // the limit that stopped the solve from the callback
  bool finalized_ = false;
};

// One application for the process, created on first use and only ever touched under the lock.
std::mutex& IpoptMutex() {
  static std::mutex mutex;
  return mutex;
}

Ipopt::SmartPtr<Ipopt::IpoptApplication>& Application() {
  static Ipopt::SmartPtr<Ipopt::IpoptApplication> app = [] {
    Ipopt::SmartPtr<Ipopt::IpoptApplication> a = IpoptApplicationFactory();
    a->Options()->SetStringValue("sb", "yes");  // no banner
    a->Options()->SetIntegerValue("print_level", 0);
    a->Options()->SetStringValue("hessian_approximation", "exact");
    a->Options()->SetNumericValue("tol", 1e-9);
    a->Options()->SetNumericValue("constr_viol_tol", 1e-10);
    a->Options()->SetNumericValue("acceptable_tol", 1e-6);
    a->Options()->SetNumericValue("acceptable_constr_viol_tol", 1e-9);
    // Options come from here only: Initialize() would also read an "ipopt.opt" file from the
    // current directory, letting a stray file change the planner's behaviour.
    std::istringstream no_options_file;
    const Ipopt::ApplicationReturnStatus status = a->Initialize(no_options_file);
    GRASP_CHECK_LOGIC(status == Ipopt::Solve_Succeeded, "Ipopt failed to initialise: " << status);
    return a;
  }();
  return app;
}

}  // namespace

SolveOutcome SolveWithIpopt(GraspProblem& problem, const PalmPoint& start, const SolveLimits& limits) {
  if (std::optional<SolveOutcome> stopped = StoppedBeforeStart(start, limits)) return *stopped;

  // Ipopt's reference counts are not atomic, and the application keeps a reference to the last
  // problem until the next solve releases it (in another thread, under the lock): every reference
  // to our TNLP is taken and dropped under the lock, and only a copy of its outcome leaves it.
  bool finalized = false;
  SolveOutcome outcome;
  {
    std::lock_guard<std::mutex> lock(IpoptMutex());
    Ipopt::SmartPtr<GraspTnlp> tnlp = new GraspTnlp(problem, start, limits);
    Ipopt::SmartPtr<Ipopt::IpoptApplication>& app = Application();
    app->Options()->SetIntegerValue("max_iter", limits.max_iterations);
    const double remaining =
        std::chrono::duration<double>(limits.deadline - std::chrono::steady_clock::now()).count();
    // The wall-clock deadline is polled every iteration (intermediate_callback). max_cpu_time is
    // only a backstop: it counts the whole process's CPU time, so it is scaled by the cores.
    const double cores = std::max(1u, std::thread::hardware_concurrency());
    app->Options()->SetNumericValue("max_cpu_time", std::clamp(remaining * cores, 1e-6, 1e6));
    app->OptimizeTNLP(Ipopt::SmartPtr<Ipopt::TNLP>(GetRawPtr(tnlp)));
    finalized = tnlp->finalized();
    if (finalized) outcome = tnlp->outcome();
  }
  if (!finalized) {  // Ipopt gave up before it had a point (e.g. evaluation error)
    SolveOutcome none;
    none.x = start;
    none.termination = Termination::kSolverFailure;
    return none;
  }
  return outcome;
}

}  // namespace grasp
