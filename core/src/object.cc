#include "grasp/object.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "segment_search.h"

namespace grasp {
namespace {

Eigen::Vector3d Direction(const Eigen::Vector3d& v) {
  const double n = v.norm();
  return n > 0.0 ? Eigen::Vector3d(v / n) : Eigen::Vector3d::UnitZ();
}

// The point of segment a–b nearest p: its parameter in [0, 1].
double ClosestParameter(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& p) {
  const Eigen::Vector3d ab = b - a;
  const double l2 = ab.squaredNorm();
  return l2 > 0.0 ? std::clamp((p - a).dot(ab) / l2, 0.0, 1.0) : 0.0;
}

// Signed distance of p_B (box frame) to the box of half edges h, and its gradient in the box frame.
double BoxDistance(const Eigen::Vector3d& h, const Eigen::Vector3d& p_B, Eigen::Vector3d* gradient) {
  const Eigen::Vector3d d = p_B.cwiseAbs() - h;  // per axis, > 0 outside that slab
  const Eigen::Vector3d sign = p_B.unaryExpr([](double x) { return x < 0.0 ? -1.0 : 1.0; });
  if ((d.array() > 0.0).any()) {  // outside: the distance to the nearest surface point
    const Eigen::Vector3d outside = d.cwiseMax(0.0);
    if (gradient != nullptr) *gradient = Direction(outside.cwiseProduct(sign));
    return outside.norm();
  }
  int axis = 0;  // inside: the depth below the nearest face
  d.maxCoeff(&axis);
  if (gradient != nullptr) *gradient = sign[axis] * Eigen::Vector3d::Unit(axis);
  return d[axis];
}

}  // namespace

ObjectShape ObjectShape::Sphere(const Eigen::Vector3d& center, double radius) {
  ObjectShape s;
  s.kind = Kind::kSphere;
  s.a = center;
  s.radius = radius;
  return s;
}

ObjectShape ObjectShape::Box(const Eigen::Isometry3d& X_WB, const Eigen::Vector3d& size) {
  ObjectShape s;
  s.kind = Kind::kBox;
  s.X_WB = X_WB;
  s.half_size = 0.5 * size;
  return s;
}

ObjectShape ObjectShape::Capsule(const Eigen::Vector3d& a, const Eigen::Vector3d& b, double radius) {
  ObjectShape s;
  s.kind = Kind::kCapsule;
  s.a = a;
  s.b = b;
  s.radius = radius;
  return s;
}

double SignedDistance(const ObjectShape& shape, const Eigen::Vector3d& p, Eigen::Vector3d* gradient) {
  switch (shape.kind) {
    case ObjectShape::Kind::kSphere: {
      if (gradient != nullptr) *gradient = Direction(p - shape.a);
      return (p - shape.a).norm() - shape.radius;
    }
    case ObjectShape::Kind::kCapsule: {
      const Eigen::Vector3d q = shape.a + ClosestParameter(shape.a, shape.b, p) * (shape.b - shape.a);
      if (gradient != nullptr) *gradient = Direction(p - q);
      return (p - q).norm() - shape.radius;
    }
    case ObjectShape::Kind::kBox: {
      const double d = BoxDistance(shape.half_size, shape.X_WB.inverse() * p, gradient);
      if (gradient != nullptr) *gradient = shape.X_WB.linear() * *gradient;
      return d;
    }
  }
  return std::numeric_limits<double>::infinity();
}

double SignedDistance(const GraspObject& object, const Eigen::Vector3d& p, Eigen::Vector3d* gradient) {
  double best = std::numeric_limits<double>::infinity();
  Eigen::Vector3d g;
  for (const ObjectShape& s : object.shapes) {
    const double d = SignedDistance(s, p, &g);
    if (d < best) {
      best = d;
      if (gradient != nullptr) *gradient = g;
    }
  }
  return best;
}

SegmentApproach SegmentDistance(const ObjectShape& shape, const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  SegmentApproach out;
  if (shape.kind == ObjectShape::Kind::kSphere) {
    out.s = ClosestParameter(a, b, shape.a);
  } else {
    // The signed distance of a convex shape is convex along the segment (segment_search.h).
    const Eigen::Vector3d ab = b - a;
    // A box's in its own frame (the segment turned once, not every point).
    const bool box = shape.kind == ObjectShape::Kind::kBox;
    const Eigen::Vector3d a_B = box ? Eigen::Vector3d(shape.X_WB.inverse() * a) : a;
    const Eigen::Vector3d ab_B = box ? Eigen::Vector3d(shape.X_WB.linear().transpose() * ab) : ab;
    out.s = SegmentMinimiser([&](double s) {
      Eigen::Vector3d g;
      if (box) {
        (void)BoxDistance(shape.half_size, a_B + s * ab_B, &g);
        return g.dot(ab_B);
      }
      (void)SignedDistance(shape, a + s * ab, &g);
      return g.dot(ab);
    });
  }
  out.distance = SignedDistance(shape, a + out.s * (b - a), &out.gradient);
  return out;
}

}  // namespace grasp
