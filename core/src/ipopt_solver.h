#pragma once

// The Ipopt back end (private: no Ipopt type leaves ipopt_solver.cc).

#include "grasp_problem.h"
#include "solver_common.h"

namespace grasp {

/// Solves `problem` from `start` with Ipopt (exact Hessian). Serialised process-wide: Ipopt
/// 3.11.9 with MUMPS crashes when two solves run at once in one process. Polls `limits` every
/// iteration, so it stops at most one iteration after the deadline or a stop request.
[[nodiscard]] SolveOutcome SolveWithIpopt(GraspProblem& problem, const PalmPoint& start,
                                          const SolveLimits& limits);

}  // namespace grasp
