#pragma once

// The grasped object: a union of simple convex shapes in world, and the signed distances the
// planner keeps the hand's links outside of (collision.h).
//
// A signed distance is positive outside a shape, negative inside (the depth of the deepest point),
// zero on its surface. Each shape's is a convex function of the point, so the distance of a
// segment (the smallest over its points) is found by a one-dimensional convex search, and its
// derivative with respect to the segment's end points follows from the envelope theorem: only the
// closest point moves it.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <vector>

namespace grasp {

struct ObjectShape {
  enum class Kind { kSphere, kBox, kCapsule };
  Kind kind = Kind::kSphere;
  /// Sphere: the centre. Capsule: the segment's end points a and b.
  Eigen::Vector3d a = Eigen::Vector3d::Zero();
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  double radius = 0.0;  ///< sphere and capsule (m, > 0)
  /// Box: its centre and orientation in world, and half its edge lengths along its own axes.
  Eigen::Isometry3d X_WB = Eigen::Isometry3d::Identity();
  Eigen::Vector3d half_size = Eigen::Vector3d::Zero();

  [[nodiscard]] static ObjectShape Sphere(const Eigen::Vector3d& center, double radius);
  [[nodiscard]] static ObjectShape Box(const Eigen::Isometry3d& X_WB, const Eigen::Vector3d& size);
  [[nodiscard]] static ObjectShape Capsule(const Eigen::Vector3d& a, const Eigen::Vector3d& b, double radius);
};

/// The object: the union of its shapes (none: no object, planning ignores it).
struct GraspObject {
  std::vector<ObjectShape> shapes;
  [[nodiscard]] bool empty() const { return shapes.empty(); }
};

/// The most shapes an object may have (each adds a row per hand link to the planning problem).
inline constexpr int kMaxObjectShapes = 16;

/// Signed distance of point p to the shape (m), and its gradient (a unit vector: the outward
/// direction from the shape's nearest surface point) in `gradient` when given.
double SignedDistance(const ObjectShape& shape, const Eigen::Vector3d& p, Eigen::Vector3d* gradient = nullptr);

/// The union's signed distance: the smallest over its shapes (+∞ without shapes).
double SignedDistance(const GraspObject& object, const Eigen::Vector3d& p, Eigen::Vector3d* gradient = nullptr);

/// The closest approach of segment a–b to a shape: the smallest signed distance over the segment's
/// points, the segment parameter s ∈ [0, 1] of the point that has it (a + s·(b − a)) and the
/// gradient there. ∂distance/∂a = (1 − s)·gradient, ∂distance/∂b = s·gradient.
struct SegmentApproach {
  double distance = 0.0;
  double s = 0.0;
  Eigen::Vector3d gradient = Eigen::Vector3d::UnitZ();
};
[[nodiscard]] SegmentApproach SegmentDistance(const ObjectShape& shape, const Eigen::Vector3d& a,
                                              const Eigen::Vector3d& b);

}  // namespace grasp
