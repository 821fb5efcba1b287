#pragma once

// The interior-point fast path (private; Solver::kInteriorPoint, and kAuto's first search): a dense
// primal-dual interior-point method for the epigraph NLP, written for its structure.
//
//   minimise −t  subject to  c(x) = 0  (the contact rows, nonlinear),  A·x ≤ b  (the dexterity rows)
//
// The dexterity rows are linear in x, so a start is made strictly feasible for them by lowering t,
// and the fraction-to-boundary rule keeps every iterate so: the barrier needs no slack variables.
// Each Newton step is solved in the null space of the contact Jacobian (a column-pivoted
// Householder QR of Jᵀ, n × 3m with n ≤ ~30, whose diagonal also tests J's rank): the reduced
// Hessian of the Lagrangian plus barrier is factorised by Cholesky and shifted by δ·I until it is
// positive definite (nonconvexity), and an ℓ1 merit function with a second-order correction
// globalises the step. Exact second derivatives
// (kinematics.h). Buffers are sized once per solve; no global state: solves run in parallel.

#include <Eigen/QR>

#include "grasp_problem.h"
#include "solver_common.h"

namespace grasp {

struct InteriorPointOptions {
  /// Initial barrier parameter: 0.1 from a cold start; smaller from a warm start near the answer.
  double initial_mu = 0.1;
  /// How far below the start's DXT t starts (the start's dexterity slack).
  double initial_slack = 0.1;
  double tolerance = 1e-9;  ///< on the scaled KKT error
  /// Stop, unconverged, once the barrier parameter is down to this (0 = solve to the end): a
  /// coarse solve that ranks a start's basin for a fraction of the cost.
  double stop_mu = 0.0;
};

/// Where a coarse solve stopped, to go on from (start.t, the multipliers and μ).
struct InteriorPointState {
  Eigen::VectorXd z, lambda;
  double mu = 0.0;
  bool valid = false;  ///< the coarse solve reached stop_mu (else it failed or converged first)
};

/// The rank test of the contact Jacobian J (me rows), from the column-pivoted QR of Jᵀ: true when
/// R's smallest diagonal entry (the last: pivoting orders them by size) is above 1e-12 of the
/// largest (or of 1). An unpivoted QR's diagonal does not reveal the rank: it can stay near 1 for a
/// J whose smallest singular value is below 1e-14.
[[nodiscard]] bool FullRowRank(const Eigen::ColPivHouseholderQR<Eigen::MatrixXd>& qr_of_Jt, int me);

/// Polls `limits` every iteration.
/// With `resume` (from a coarse solve of the same problem, `start` its point), goes on from there;
/// with `state`, records where a coarse solve stopped.
[[nodiscard]] SolveOutcome SolveWithInteriorPoint(GraspProblem& problem, const PalmPoint& start,
                                                  const SolveLimits& limits,
                                                  const InteriorPointOptions& options = {},
                                                  const InteriorPointState* resume = nullptr,
                                                  InteriorPointState* state = nullptr);

}  // namespace grasp
