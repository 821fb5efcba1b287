#pragma once

// Distances between one of the hand's collision bodies (hand_model.h: CollisionBody) and one shape
// of the object (object.h), with the body's point that has it and the direction that moves it.
//
// Each body and each shape is a convex core inflated by a radius: a sphere is a point and its
// radius, a capsule a segment and its radius, a box or a cylinder itself (radius 0). The distance
// is the least signed distance, over the points of one core, to the other inflated set, less the
// first's radius:
//   · a sphere or capsule body: over its segment, the shape's signed distance (object.h), less the
//     body's radius;
//   · a box or cylinder body against a sphere or capsule: over the shape's segment, the body's signed
//     distance, less the shape's radius;
//   · a box body against a box: over the twelve edges of each box, the other box's signed distance.
//     Apart, two convex polytopes are nearest at an edge of one of them (a vertex lies on an edge;
//     two parallel faces are nearest along the boundary of their overlap, on an edge of one of them),
//     so this is the distance; overlapping, an edge of one enters the other, so it is negative;
//   · a cylinder body against a box: the capsule around the cylinder (its axis and radius), whose
//     distance is at most the cylinder's and falls short of it by at most the radius near the
//     cylinder's ends (BodyApproach::exact is false).
// Apart, each is the Euclidean distance between the two sets (exact for all but the last); it is 0
// touching and negative overlapping. Convex along a segment, each least is found to the last bits
// (segment_search.h), and its derivative follows from the envelope theorem: with the body's point
// p_body held fixed on the body, ∂distance = normal · ∂p_body.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <limits>

#include "grasp/hand_model.h"
#include "grasp/object.h"

namespace grasp {

/// A collision body placed in world: its kind and sizes (CollisionBody) and its frame X_WB
/// (kinematics.h: BodyPose). Cylinders and capsules lie along the frame's z, centred on its origin.
struct PlacedBody {
  BodyShape shape = BodyShape::kSphere;
  Eigen::Isometry3d X_WB = Eigen::Isometry3d::Identity();
  double radius = 0.0;
  double length = 0.0;
  Eigen::Vector3d size = Eigen::Vector3d::Zero();
};

[[nodiscard]] PlacedBody PlaceBody(const CollisionBody& body, const Eigen::Isometry3d& X_WB);

/// Signed distance of point p (world) to the body (m), and its gradient (unit) when asked.
double SignedDistance(const PlacedBody& body, const Eigen::Vector3d& p, Eigen::Vector3d* gradient = nullptr);

/// A body's closest approach to a shape.
struct BodyApproach {
  double distance = std::numeric_limits<double>::infinity();  ///< signed (m): < 0 overlapping
  /// The body's point nearest the shape (world): on its surface apart, its deepest point overlapping.
  Eigen::Vector3d p_body = Eigen::Vector3d::Zero();
  /// Unit: moving the body by δ (p_body with it) changes the distance by normal · δ.
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();
  /// Whether the distance is the sets' own; false: a lower bound (a cylinder against a box).
  bool exact = true;
};

[[nodiscard]] BodyApproach BodyDistance(const PlacedBody& body, const ObjectShape& shape);

}  // namespace grasp
