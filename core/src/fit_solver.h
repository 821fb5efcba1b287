#pragma once

// The back end for contact sets that fix the posture (private to the core).
//
// When the contacts give more equations than the hand has unknowns (3 per contact against the
// palm position and the variables of the contacting fingers — the BarrettHand, whose fingers have
// one or two motors each, is the common case), Ipopt refuses the problem ("too few degrees of
// freedom") and there is nothing to trade off: a consistent set of contacts is met by isolated
// postures only. This solver finds one by Levenberg–Marquardt on the contact residuals over
// (palm position, variables); the multi-start search then keeps the most dexterous one found.

#include "grasp_problem.h"
#include "solver_common.h"

namespace grasp {

[[nodiscard]] SolveOutcome SolveByContactFit(GraspProblem& problem, const PalmPoint& start,
                                             const SolveLimits& limits);

}  // namespace grasp
