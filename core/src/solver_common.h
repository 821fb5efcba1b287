#pragma once

// What every palm-optimisation back end takes and gives (private to the core).

#include <Eigen/Core>
#include <chrono>
#include <optional>
#include <vector>

#include "grasp/status.h"
#include "grasp/stop_token.h"

namespace grasp {

/// The one sparse-to-dense assembly of the back ends: adds each triplet (rows[e], cols[e],
/// values[e]) whose row lies in [first_row, first_row + out.rows()) and whose column is below
/// out.cols() to out(row − first_row, col), and with `mirror` (a lower-triangle Hessian) its
/// off-diagonal entries to out(col, row) too. `out` is not cleared: the caller zeroes it.
template <class Dense>
void AddTriplets(const std::vector<int>& rows, const std::vector<int>& cols, const double* values, int first_row,
                 Dense&& out, bool mirror = false) {
  for (size_t e = 0; e < rows.size(); ++e) {
    const int r = rows[e] - first_row;
    if (r < 0 || r >= out.rows() || cols[e] >= out.cols()) continue;
    out(r, cols[e]) += values[e];
    if (mirror && r != cols[e]) out(cols[e], r) += values[e];
  }
}

/// The stop conditions of one solve.
struct SolveLimits {
  std::chrono::steady_clock::time_point deadline = std::chrono::steady_clock::time_point::max();
  const StopToken* stop = nullptr;
  int max_iterations = 200;

  /// Why the solve must stop now (kCancelled, kTimeBudget); none while it may go on.
  [[nodiscard]] std::optional<Termination> Check() const {
    if (stop != nullptr && stop->StopRequested()) return Termination::kCancelled;
    if (std::chrono::steady_clock::now() >= deadline) return Termination::kTimeBudget;
    return std::nullopt;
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
  /// Stopped on purpose before the end, to be resumed (the fast path's coarse phase, down to
  /// InteriorPointOptions::stop_mu): the solve has not ended, and `termination` says nothing about it.
  bool paused = false;
  /// How the solve ended: kConverged exactly when `converged`.
  Termination termination = Termination::kConverged;
};

/// The outcome of a solve the limits stop before it begins (the start, no iterations, why); none
/// when it may begin.
[[nodiscard]] inline std::optional<SolveOutcome> StoppedBeforeStart(const PalmPoint& start,
                                                                   const SolveLimits& limits) {
  const std::optional<Termination> stop = limits.Check();
  if (!stop) return std::nullopt;
  SolveOutcome out;
  out.x = start;
  out.termination = *stop;
  return out;
}

}  // namespace grasp
