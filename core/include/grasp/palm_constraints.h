#pragma once

// Where the palm may be: the palm region and approach cone of PlanOptions and their tolerances, and
// the orientation bound's limit — what the planner's options and the NLP (grasp_problem.h) share,
// in a header of their own so the NLP does not depend on the planner.

#include <Eigen/Core>

namespace grasp {

/// The largest PlanOptions::max_orientation_change accepted (rad): the rotation parametrisation
/// about the human orientation is singular at π.
inline constexpr double kMaxOrientationChange = 3.0;

/// PlanOptions::palm_region: an axis-aligned box in world the palm link origin (PlanResult::X_WL's
/// translation) must lie in, lower < upper on every axis (m).
struct PalmRegion {
  Eigen::Vector3d lower = Eigen::Vector3d::Zero();
  Eigen::Vector3d upper = Eigen::Vector3d::Zero();
};

/// PlanOptions::approach: the palm's approach axis — `palm_axis` in the paper's palm frame F
/// (HandModel::X_LF; by default F's +z, the palm normal on the palmar side, the way the open palm
/// moves towards the object) — turned into world by the answer's orientation must lie within
/// `max_angle` (rad, 0 < max_angle ≤ π) of `direction` (world; any length but 0, normalised).
struct ApproachCone {
  Eigen::Vector3d direction = Eigen::Vector3d::UnitZ();
  double max_angle = 0.0;
  Eigen::Vector3d palm_axis = Eigen::Vector3d::UnitZ();
};

/// p moved into the box centre ± inside · half (0 < inside ≤ 1; for PlanOptions::palm_region, its
/// centre and half-size), axis by axis; unchanged when already there.
[[nodiscard]] inline Eigen::Vector3d ClampIntoBox(const Eigen::Vector3d& p, const Eigen::Vector3d& centre,
                                                  const Eigen::Vector3d& half, double inside) {
  const Eigen::Vector3d margin = inside * half;
  return p.cwiseMax(centre - margin).cwiseMin(centre + margin);
}

/// A palm origin this far (m) outside PlanOptions::palm_region, or an approach axis this far (rad)
/// outside PlanOptions::approach's cone, still counts as inside (the solvers' tolerance).
inline constexpr double kRegionTolerance = 1e-6;
/// The least extent (m) of PlanOptions::palm_region on each axis.
inline constexpr double kMinRegionSize = 1e-4;

}  // namespace grasp
