#include "grasp/status.h"

namespace grasp {

std::string_view ToString(PlanStatus status) {
  switch (status) {
    case PlanStatus::kOptimal:
      return "optimal";
    case PlanStatus::kFeasible:
      return "feasible";
    case PlanStatus::kUnreachable:
      return "unreachable";
    case PlanStatus::kLimitsViolated:
      return "limits violated";
    case PlanStatus::kIncomplete:
      return "incomplete";
    case PlanStatus::kColliding:
      return "colliding";
  }
  return "unknown";
}

std::string_view ToString(Termination termination) {
  switch (termination) {
    case Termination::kConverged:
      return "converged";
    case Termination::kIterationLimit:
      return "iteration limit";
    case Termination::kTimeBudget:
      return "time budget";
    case Termination::kCancelled:
      return "cancelled";
    case Termination::kSolverFailure:
      return "solver failure";
  }
  return "unknown";
}

}  // namespace grasp
