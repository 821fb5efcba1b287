#pragma once

// Grasp quality from the contacts alone (positions and the object's outward surface normals):
// whether the grasp is force-closure and its Ferrari–Canny ε, the radius of the largest ball about
// the origin inside the grasp wrench space (the convex hull of the primitive contact wrenches; the
// "L1" metric: the contact forces' normal components sum to at most 1). Friction cones are
// linearised into pyramids with `cone_edges` edges; torques are divided by a characteristic length
// so that forces and torques are commensurable and ε has the unit of a force (per unit of normal
// force), independent of the object's size.

#include <Eigen/Core>

#include <optional>
#include <string>
#include <vector>

namespace grasp {

enum class ContactModel {
  kPointWithFriction,  ///< force in the friction cone, no moment
  kSoftFinger,         ///< also a moment about the normal, up to torsional_friction × normal force
};

/// The most primitive wrenches (contacts × cone edges, × 2 for soft fingers) one evaluation takes.
/// The hull's cost grows steeply with them (6-D) and qhull cannot be interrupted, so this bound is
/// what keeps one evaluation short: on a 2-core machine (`graspplan_bench
/// --benchmark_filter=GraspQuality`) 96 wrenches took ~0.11 s and 128 ~0.24 s; 192 (3 contacts × 64
/// edges, measured once while choosing the bound) took ~1.6 s.
inline constexpr int kMaxPrimitiveWrenches = 128;

struct GraspQualityOptions {
  double friction = 0.5;  ///< Coulomb coefficient μ ≥ 0
  int cone_edges = 8;     ///< edges of each linearised friction cone (3 to 64)
  ContactModel model = ContactModel::kPointWithFriction;
  /// Soft finger: the torsional coefficient (m): moment about the normal ≤ this × normal force.
  double torsional_friction = 0.0;
  /// Torques are divided by this (m); 0 = the largest distance of a contact from `center`.
  double characteristic_length = 0.0;
  /// Torque reference (the object's centre, world); unset = the contacts' centroid.
  std::optional<Eigen::Vector3d> center;
};

struct QualityContact {
  Eigen::Vector3d position;  ///< world
  Eigen::Vector3d normal;    ///< the object's outward surface normal there (any length > 0)
};

struct GraspQuality {
  bool force_closure = false;  ///< the origin strictly inside the grasp wrench space
  double epsilon = 0.0;        ///< Ferrari–Canny ε (0 when not force-closure)
  double characteristic_length = 0.0;  ///< the torque scale used (m)
  int primitive_wrenches = 0;          ///< cone edges over all contacts (× 2 for soft fingers)
  std::string message;                 ///< why not force-closure, when it is not
};

/// The primitive wrenches `contacts` contacts make under `options`: contacts × cone edges, × 2 for
/// soft fingers (each edge with either sign of the torsional moment).
[[nodiscard]] inline int PrimitiveWrenches(int contacts, const GraspQualityOptions& options) {
  return contacts * options.cone_edges * (options.model == ContactModel::kSoftFinger ? 2 : 1);
}

/// The quality of a grasp by `contacts`. Throws std::invalid_argument for bad options, a
/// non-finite or zero normal, or more than kMaxPrimitiveWrenches wrenches. Degenerate wrench sets (all in a hyperplane of the 6-D wrench space,
/// e.g. two frictionless contacts) are not force-closure, ε = 0.
[[nodiscard]] GraspQuality EvaluateGraspQuality(const std::vector<QualityContact>& contacts,
                                                const GraspQualityOptions& options = {});

}  // namespace grasp
