#pragma once

// What the planner's options and results share with the rest of the core: the back ends (Solver)
// and their one name table, and the tolerances an answer is judged by. A leaf header, so that the
// core's own files need not include planner.h (only planner.cc does).

#include <string_view>

namespace grasp {

enum class Solver {
  kAuto,     ///< the default: the interior-point fast path, with Ipopt where it does not end converged,
             ///< on every contact and within limits
  kIpopt,    ///< epigraph NLP with exact first and second derivatives, several starts (a least-squares
             ///< contact fit instead when the contacts leave the hand no freedom)
  kPenalty,  ///< the paper's baseline: palm position by a penalty method, joints by finger IK
  kSlsqp,    ///< the same NLP by NLopt's dense SLSQP (no lock: solves run in parallel), several starts
  kInteriorPoint,  ///< the fast path alone: our dense interior-point method (no lock), no Ipopt fallback
};

/// "auto", "ipopt", "penalty", "slsqp" or "interior-point": also SolveStats::solver's name of the
/// back end that found the answer.
[[nodiscard]] std::string_view ToString(Solver solver);

/// A fingertip within this distance (m) of its contact counts as on it.
inline constexpr double kContactTolerance = 1e-6;
/// A contact farther than this (m) from the object's surface is named in the answer's message.
inline constexpr double kSurfaceTolerance = 1e-3;
/// A clearance this far (m) below the required one still counts as clear (the solvers' tolerance).
inline constexpr double kClearanceTolerance = 1e-6;

}  // namespace grasp
