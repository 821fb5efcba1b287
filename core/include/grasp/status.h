#pragma once

// Outcomes of a plan: expected results are values, never exceptions.

#include <string_view>

namespace grasp {

/// What the planner found (API.md PlanStatus).
enum class PlanStatus {
  kOptimal,         ///< converged; every fingertip on its contact, every joint within limits
  kFeasible,        ///< stopped early (time or iteration limit) at a feasible answer
  kUnreachable,     ///< some contact was not reached from any palm position tried
  kLimitsViolated,  ///< every contact reached, but not with all joints within limits
};

/// Why the solver stopped.
enum class Termination {
  kConverged,       ///< every start ran to its solver's own end
  kIterationLimit,  ///< the best start hit the iteration limit
  kTimeBudget,      ///< the time budget or deadline ran out
  kCancelled,       ///< the stop token was set
};

[[nodiscard]] std::string_view ToString(PlanStatus status);
[[nodiscard]] std::string_view ToString(Termination termination);

}  // namespace grasp
