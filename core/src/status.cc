#include "grasp/status.h"

#include "grasp/planner.h"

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

std::string_view ToString(Solver solver) {
  switch (solver) {
    case Solver::kAuto:
      return "auto";
    case Solver::kIpopt:
      return "ipopt";
    case Solver::kPenalty:
      return "penalty";
    case Solver::kSlsqp:
      return "slsqp";
    case Solver::kInteriorPoint:
      return "interior-point";
  }
  return "unknown";
}

}  // namespace grasp
