#include "grasp/body_distance.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <utility>

#include "segment_search.h"

namespace grasp {
namespace {

using Segment = std::pair<Eigen::Vector3d, Eigen::Vector3d>;

// A sphere's or capsule's core segment (a sphere's: its centre twice) and radius, world.
Segment CoreSegment(const Eigen::Isometry3d& X_WB, double length) {
  const Eigen::Vector3d half = 0.5 * length * Eigen::Vector3d::UnitZ();
  return {X_WB * (-half), X_WB * half};
}

// Signed distance of p_B (the cylinder's frame) to a cylinder of radius r and half length h along
// z, and its gradient in that frame.
double CylinderDistance(double r, double h, const Eigen::Vector3d& p_B, Eigen::Vector3d* gradient) {
  const double rho = p_B.head<2>().norm();
  const Eigen::Vector3d radial =
      rho > 0.0 ? Eigen::Vector3d(p_B.x() / rho, p_B.y() / rho, 0.0) : Eigen::Vector3d::UnitX();
  const Eigen::Vector3d axial = (p_B.z() < 0.0 ? -1.0 : 1.0) * Eigen::Vector3d::UnitZ();
  const double dr = rho - r, dz = std::abs(p_B.z()) - h;
  if (dr > 0.0 || dz > 0.0) {
    const double out_r = std::max(dr, 0.0), out_z = std::max(dz, 0.0);
    const double d = std::hypot(out_r, out_z);
    if (gradient != nullptr) *gradient = (out_r * radial + out_z * axial) / d;
    return d;
  }
  if (gradient != nullptr) *gradient = dr > dz ? radial : axial;
  return std::max(dr, dz);
}

// The twelve edges of a box of half edges h, world.
std::array<Segment, 12> BoxEdges(const Eigen::Isometry3d& X_WB, const Eigen::Vector3d& h) {
  std::array<Segment, 12> edges;
  int n = 0;
  for (int corner = 0; corner < 8; ++corner) {
    const Eigen::Vector3d c((corner & 1) ? h.x() : -h.x(), (corner & 2) ? h.y() : -h.y(),
                            (corner & 4) ? h.z() : -h.z());
    for (int axis = 0; axis < 3; ++axis) {
      if (corner & (1 << axis)) continue;  // each edge once: from its corner on the axis's minus side
      Eigen::Vector3d d = c;
      d[axis] = h[axis];
      edges[n++] = {X_WB * c, X_WB * d};
    }
  }
  return edges;
}

// A sphere or capsule body against the shape: over its segment, the shape's signed distance.
BodyApproach CoreAgainstShape(const Segment& core, double radius, const ObjectShape& shape) {
  const SegmentApproach hit = SegmentDistance(shape, core.first, core.second);
  BodyApproach out;
  out.distance = hit.distance - radius;
  out.normal = hit.gradient;
  out.p_body = core.first + hit.s * (core.second - core.first) - radius * hit.gradient;
  return out;
}

// A box or cylinder body against segment a–b inflated by `radius`: over the segment, the body's
// signed distance (convex along it).
BodyApproach BodyAgainstSegment(const PlacedBody& body, const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                                double radius) {
  const Eigen::Vector3d ab = b - a;
  const double s = SegmentMinimiser([&](double t) {
    Eigen::Vector3d g;
    (void)SignedDistance(body, a + t * ab, &g);
    return g.dot(ab);
  });
  const Eigen::Vector3d q = a + s * ab;
  Eigen::Vector3d g;
  const double d = SignedDistance(body, q, &g);
  BodyApproach out;
  out.distance = d - radius;
  out.normal = -g;         // the body moving by δ moves its surface past q by g·δ
  out.p_body = q - d * g;  // the body's surface point nearest q
  return out;
}

void KeepLeast(BodyApproach& best, const BodyApproach& candidate) {
  if (candidate.distance < best.distance) best = candidate;
}

}  // namespace

PlacedBody PlaceBody(const CollisionBody& body, const Eigen::Isometry3d& X_WB) {
  return {body.shape, X_WB, body.radius, body.length, body.size};
}

double SignedDistance(const PlacedBody& body, const Eigen::Vector3d& p, Eigen::Vector3d* gradient) {
  double d = 0.0;
  switch (body.shape) {
    case BodyShape::kSphere:
    case BodyShape::kCapsule: {
      const Segment core = CoreSegment(body.X_WB, body.shape == BodyShape::kSphere ? 0.0 : body.length);
      return SignedDistance(ObjectShape::Capsule(core.first, core.second, body.radius), p, gradient);
    }
    case BodyShape::kBox:
      return SignedDistance(ObjectShape::Box(body.X_WB, body.size), p, gradient);
    case BodyShape::kCylinder:
      d = CylinderDistance(body.radius, 0.5 * body.length, body.X_WB.inverse() * p, gradient);
      if (gradient != nullptr) *gradient = body.X_WB.linear() * *gradient;
      return d;
  }
  return std::numeric_limits<double>::infinity();
}

BodyApproach BodyDistance(const PlacedBody& body, const ObjectShape& shape) {
  const bool round_body = body.shape == BodyShape::kSphere || body.shape == BodyShape::kCapsule;
  if (round_body) {
    return CoreAgainstShape(CoreSegment(body.X_WB, body.shape == BodyShape::kSphere ? 0.0 : body.length),
                            body.radius, shape);
  }
  if (shape.kind != ObjectShape::Kind::kBox) {
    const Eigen::Vector3d b = shape.kind == ObjectShape::Kind::kSphere ? shape.a : shape.b;
    return BodyAgainstSegment(body, shape.a, b, shape.radius);
  }
  if (body.shape == BodyShape::kCylinder) {
    BodyApproach out = CoreAgainstShape(CoreSegment(body.X_WB, body.length), body.radius, shape);
    out.exact = false;
    return out;
  }
  BodyApproach best;
  for (const Segment& edge : BoxEdges(body.X_WB, 0.5 * body.size)) {
    KeepLeast(best, CoreAgainstShape(edge, 0.0, shape));
  }
  for (const Segment& edge : BoxEdges(shape.X_WB, shape.half_size)) {
    KeepLeast(best, BodyAgainstSegment(body, edge.first, edge.second, 0.0));
  }
  return best;
}

}  // namespace grasp
