#pragma once

// A proven upper bound on the DXT of any posture that puts every contacting fingertip on its
// contact with every joint within its limits, the palm origin in the searched box and the palm's
// orientation within a stated angle of a reference: a branch-and-bound over palm poses.
//
// For a fixed palm pose X the fingers do not interact, so
//     DXT*  ≤  max_X  min( min_k g_k(X⁻¹ c_k),  b_free )
// where g_k(y) is the largest dexterity finger k's own joints can have with its tip at y, and
// b_free the largest dexterity of the joints no contacting finger moves (exact, a 1-D search per
// variable). Over a box of palm poses P, g_k is bounded by the largest dexterity of any cell of the
// finger's joint space (finger_cells.h) whose fingertip enclosure, placed by some pose of P, can
// meet c_k. Boxes are split, largest bound first; a box whose cells cannot meet some contact
// holds no posture. The bound reported is the largest bound of any box left (open or pruned).
//
// What it relaxes (so the bound may only be higher than the true optimum, never lower): the
// object (no collision rows); the approach cone and a stream's step bound; a variable shared by two
// contacting fingers is free in each finger's own problem (Barrett's spread).
//
// The search box of palm origins is derived, not guessed: where every finger's reachable set (its
// enclosure over the joint limits, cut in cells) placed at its contact can hold the palm origin,
// intersected with the palm region when one is given.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "grasp/hand_model.h"
#include "grasp/inverse_kinematics.h"
#include "solver_common.h"

namespace grasp::search {

struct CertifyProblem {
  const HandModel* model = nullptr;
  std::vector<FingerTarget> targets;  ///< the contacts (at least one)
  /// The reference orientation (world from the palm link L); the orientation searched is
  /// R_ref · Exp(r) with |r| ≤ orientation_bound (rad, 0 = fixed at R_ref, at most π = any).
  Eigen::Matrix3d R_ref = Eigen::Matrix3d::Identity();
  double orientation_bound = 0.0;
  /// The palm origin's box (world), when given; widened by the region tolerance.
  std::optional<Eigen::AlignedBox3d> region;
  double tolerance = 1e-3;   ///< stop when the bound is within this of the best posture found
  int max_boxes = 20000;     ///< palm boxes split at most
  /// Joint-space cells of all fingers at most, shared out evenly (~400 bytes each: ~120 MB).
  int max_cells = 300000;
};

/// A palm pose worth a local solve: the centre of a promising box and each contacting finger's
/// best cell's centre as its posture.
struct Seed {
  Eigen::Vector3d p_WL = Eigen::Vector3d::Zero();
  Eigen::Vector3d rotation = Eigen::Vector3d::Zero();  ///< r: R = R_ref · Exp(r)
  Eigen::VectorXd q;
  double bound = 0.0;  ///< the box's bound
};

struct Certificate {
  /// The proven upper bound on DXT over the searched space; −∞ when no posture exists there.
  double bound = -std::numeric_limits<double>::infinity();
  /// The search ended by itself: the bound is within the tolerance of `lower`, or no box is left
  /// (false: stopped by the limits or the box budget; the bound still holds).
  bool complete = false;
  /// No posture in the searched space (proven): bound is −∞ and complete.
  bool infeasible = false;
  /// The best DXT of a posture seen (the lower bound given and what the seeds found).
  double lower = -std::numeric_limits<double>::infinity();
  Eigen::AlignedBox3d searched;  ///< the palm origins searched (world); empty when none
  int boxes = 0;                 ///< palm boxes split
  int seeds = 0;                 ///< local solves asked for
  std::optional<Termination> stopped;  ///< the limit that cut the search short; none: it did not
};

/// Runs the search. `lower`: the DXT of a posture already known (−∞ if none); `improve`, when
/// given, is called with promising seeds and returns the DXT of the feasible posture it found
/// from there (−∞ if none); at most `max_seeds` calls.
[[nodiscard]] Certificate Certify(const CertifyProblem& problem, const SolveLimits& limits, double lower,
                                  const std::function<double(const Seed&)>& improve = {}, int max_seeds = 0);

/// Which contacts make the space empty: every finger that cannot reach its contact alone, else
/// (`together`) a pair that cannot both; no fingers when neither could be proven in the budget.
struct Blame {
  std::vector<std::string> fingers;
  bool together = false;
};
[[nodiscard]] Blame ExplainInfeasible(const CertifyProblem& problem, const SolveLimits& limits);

}  // namespace grasp::search
