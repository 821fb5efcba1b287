#pragma once

// The NLopt back ends' one way to run NLopt (SLSQP, slsqp_solver.cc; the penalty baseline's
// Nelder–Mead, penalty_solver.cc): the stop conditions polled from the objective, NLopt's
// exceptions caught, and its result mapped to a Termination. Private to the core.

#include <nlopt.hpp>
#include <optional>
#include <stdexcept>
#include <vector>

#include "grasp/status.h"
#include "solver_common.h"

namespace grasp {

/// The stop conditions of one NLopt run, polled from its objective (NLopt has no other callback).
class NloptStop {
 public:
  NloptStop(nlopt::opt& opt, const SolveLimits& limits) : opt_(opt), limits_(limits) {}

  /// Forces the run to stop, remembering why, once a limit is hit.
  void Poll() {
    stopped_by_ = limits_.Check();
    if (stopped_by_) opt_.force_stop();
  }
  [[nodiscard]] const std::optional<Termination>& stopped_by() const { return stopped_by_; }

 private:
  nlopt::opt& opt_;
  const SolveLimits& limits_;
  std::optional<Termination> stopped_by_;
};

/// How one NLopt run ended.
struct NloptRun {
  bool converged = false;  ///< NLopt's own tolerances were met
  Termination termination = Termination::kSolverFailure;  ///< kConverged exactly when `converged`
};

/// Runs `opt` from `x` (the best point NLopt evaluated is left in it, also when stopped early).
/// NLopt reports a forced stop, round-off and its generic failure as exceptions: they are outcomes
/// here (`stop` says which limit forced the stop; round-off and failure are kSolverFailure). Other
/// exceptions (invalid arguments, out of memory) are errors and pass through.
[[nodiscard]] inline NloptRun RunNlopt(nlopt::opt& opt, std::vector<double>& x, const NloptStop& stop) {
  nlopt::result result = nlopt::FAILURE;
  double f = 0.0;
  try {
    result = opt.optimize(x, f);
  } catch (const nlopt::forced_stop&) {
    result = nlopt::FORCED_STOP;
  } catch (const nlopt::roundoff_limited&) {
    result = nlopt::ROUNDOFF_LIMITED;
  } catch (const std::runtime_error&) {  // NLopt's generic failure
    result = nlopt::FAILURE;
  }
  NloptRun run;
  run.converged = result == nlopt::SUCCESS || result == nlopt::FTOL_REACHED || result == nlopt::XTOL_REACHED ||
                  result == nlopt::STOPVAL_REACHED;
  run.termination = result == nlopt::FORCED_STOP       ? stop.stopped_by().value_or(Termination::kSolverFailure)
                    : result == nlopt::MAXEVAL_REACHED ? Termination::kIterationLimit
                    : run.converged                    ? Termination::kConverged
                                                       : Termination::kSolverFailure;  // round-off, failure
  return run;
}

}  // namespace grasp
