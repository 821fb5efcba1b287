#pragma once

// The SLSQP back end (private; Solver::kSlsqp): the same epigraph NLP solved by NLopt's SLSQP, a
// dense sequential quadratic programming method with a quasi-Newton Hessian (run by
// nlopt_driver.h). The problem is small and dense (13 unknowns for BH-3, ~25 for a five-finger
// hand), where a dense solver costs far less than Ipopt's sparse machinery; it is reentrant, so
// solves run in parallel without a lock.

#include "grasp_problem.h"
#include "solver_common.h"

namespace grasp {

/// Polls `limits` at every evaluation and stops then.
[[nodiscard]] SolveOutcome SolveWithSlsqp(GraspProblem& problem, const PalmPoint& start,
                                          const SolveLimits& limits);

}  // namespace grasp
