#pragma once

// What every palm-optimisation back end takes and gives (private to the core).

#include <Eigen/Core>
#include <chrono>

#include "grasp/status.h"
#include "grasp/stop_token.h"

namespace grasp {

/// The stop conditions of one solve.
struct SolveLimits {
  std::chrono::steady_clock::time_point deadline = std::chrono::steady_clock::time_point::max();
  const StopToken* stop = nullptr;
  int max_iterations = 200;

  /// kConverged while the solve may go on; else why it must stop.
  [[nodiscard]] Termination Check() const {
    if (stop != nullptr && stop->StopRequested()) return Termination::kCancelled;
    if (std::chrono::steady_clock::now() >= deadline) return Termination::kTimeBudget;
    return Termination::kConverged;
  }
};

/// A point of the palm problem: palm link position in world, every hand variable, epigraph t, and
/// with a free orientation its rotation parameter v about the reference (grasp_problem.h).
struct PalmPoint {
  Eigen::Vector3d p_WL = Eigen::Vector3d::Zero();
  Eigen::VectorXd q;
  double t = 0.0;
  Eigen::Vector3d rotation = Eigen::Vector3d::Zero();
};

struct SolveOutcome {
  PalmPoint x;
  int iterations = 0;
  bool converged = false;  ///< the solver reached its own optimality test
  /// kConverged exactly when `converged`, except a solve stopped on purpose before the end (the
  /// fast path's coarse phase: kConverged with converged false, to be resumed).
  Termination termination = Termination::kConverged;
};

}  // namespace grasp
