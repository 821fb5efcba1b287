#pragma once

// Outcomes of a plan: expected results are values, never exceptions.

#include <string_view>

namespace grasp {

/// What the planner found (the proto's PlanStatus).
/// UNREACHABLE, COLLIDING and LIMITS_VIOLATED are statements about the problem: the search ran to
/// its end.
/// A search the time budget or a cancellation cut short answers FEASIBLE when its best posture is
/// on every contact and within limits, INCOMPLETE otherwise.
enum class PlanStatus {
  kOptimal,         ///< the search ran to its end, converged; on every contact, within limits
  kFeasible,        ///< on every contact and within limits, but not converged or cut short
  kUnreachable,     ///< the search ran to its end: some contact was not reached from any palm tried
                    ///< (inside PlanOptions::palm_region and approach, when given)
  kLimitsViolated,  ///< the search ran to its end: every contact reached, not within limits
  kIncomplete,      ///< cut short before a posture on every contact within limits was found
  /// With an object: every contact reached, but some link capsule is nearer the object than the
  /// required clearance (penetrates it, clearance 0) at every posture found: the least-penetrating one.
  kColliding,
};

/// Why the solver stopped.
/// Why a solve (and a plan: its best start's solve, or the search's stop) ended. One set for every
/// back end; a failed solve never counts as converged.
enum class Termination {
  kConverged,       ///< the solver's own optimality test was met (a KKT point)
  kIterationLimit,  ///< the iteration limit was hit
  kTimeBudget,      ///< the time budget or deadline ran out
  kCancelled,       ///< the stop token was set
  kSolverFailure,   ///< the solver gave up: no acceptable step, a singular system, a restoration failure
};

[[nodiscard]] std::string_view ToString(PlanStatus status);
[[nodiscard]] std::string_view ToString(Termination termination);

}  // namespace grasp
