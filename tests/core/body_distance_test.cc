// The distances of the hand's collision bodies to the object's shapes (body_distance.h) against
// FCL 0.7 on random poses: every body kind (sphere, capsule, box, cylinder) against every shape kind
// (sphere, box, capsule). FCL's unsigned distance and its collision test only (fcl_distance_test.cc
// says why).

#include "grasp/body_distance.h"

#include <fcl/geometry/shape/box.h>
#include <fcl/geometry/shape/capsule.h>
#include <fcl/geometry/shape/cylinder.h>
#include <fcl/geometry/shape/sphere.h>
#include <fcl/narrowphase/collision.h>
#include <fcl/narrowphase/collision_object.h>
#include <fcl/narrowphase/distance.h>
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <iostream>
#include <memory>
#include <random>

#include "test_util.h"

namespace grasp {
namespace {

using Object = fcl::CollisionObject<double>;

Eigen::Isometry3d At(const Eigen::Vector3d& p) {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.translation() = p;
  return X;
}

Object FclBody(const PlacedBody& b) {
  switch (b.shape) {
    case BodyShape::kSphere:
      return Object(std::make_shared<fcl::Sphere<double>>(b.radius), b.X_WB);
    case BodyShape::kBox:
      return Object(std::make_shared<fcl::Box<double>>(b.size), b.X_WB);
    case BodyShape::kCylinder:
      return Object(std::make_shared<fcl::Cylinder<double>>(b.radius, b.length), b.X_WB);
    case BodyShape::kCapsule:
      break;
  }
  return Object(std::make_shared<fcl::Capsule<double>>(b.radius, b.length), b.X_WB);
}

Object FclShape(const ObjectShape& s) {
  switch (s.kind) {
    case ObjectShape::Kind::kSphere:
      return Object(std::make_shared<fcl::Sphere<double>>(s.radius), At(s.a));
    case ObjectShape::Kind::kBox:
      return Object(std::make_shared<fcl::Box<double>>(2.0 * s.half_size), s.X_WB);
    case ObjectShape::Kind::kCapsule:
      break;
  }
  Eigen::Isometry3d X = At(0.5 * (s.a + s.b));
  X.linear() = Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitZ(), s.b - s.a).toRotationMatrix();
  return Object(std::make_shared<fcl::Capsule<double>>(s.radius, (s.b - s.a).norm()), X);
}

double FclDistance(const Object& x, const Object& y) {
  fcl::DistanceRequest<double> request;
  request.gjk_solver_type = fcl::GST_INDEP;
  fcl::DistanceResult<double> result;
  return fcl::distance(&x, &y, request, result);
}

bool FclCollide(const Object& x, const Object& y) {
  fcl::CollisionRequest<double> request;
  fcl::CollisionResult<double> result;
  return fcl::collide(&x, &y, request, result) > 0;
}

// FCL's distance of a point to a set: a sphere of 1 nm there (0 when the point is in the set).
double PointDistance(const Eigen::Vector3d& p, const Object& set) {
  return FclDistance(Object(std::make_shared<fcl::Sphere<double>>(1e-9), At(p)), set);
}

PlacedBody RandomBody(std::mt19937_64& rng, BodyShape kind) {
  std::uniform_real_distribution<double> u(-1.0, 1.0), radius(0.004, 0.015), length(0.0, 0.05),
      edge(0.005, 0.05);
  PlacedBody b;
  b.shape = kind;
  b.X_WB.linear() = testing::RandomRotation(rng);
  b.X_WB.translation() = 0.1 * Eigen::Vector3d(u(rng), u(rng), u(rng));
  b.radius = radius(rng);
  b.length = kind == BodyShape::kCylinder ? 0.005 + length(rng) : length(rng);
  b.size = Eigen::Vector3d(edge(rng), edge(rng), edge(rng));
  return b;
}

ObjectShape RandomShape(std::mt19937_64& rng, int kind) {
  std::uniform_real_distribution<double> u(-1.0, 1.0), size(0.01, 0.06);
  const Eigen::Vector3d c = 0.04 * Eigen::Vector3d(u(rng), u(rng), u(rng));
  if (kind == 0) return ObjectShape::Sphere(c, size(rng));
  if (kind == 1) {
    Eigen::Isometry3d X = At(c);
    X.linear() = testing::RandomRotation(rng);
    return ObjectShape::Box(X, 2.0 * Eigen::Vector3d(size(rng), size(rng), size(rng)));
  }
  const Eigen::Vector3d d = Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized() * size(rng);
  return ObjectShape::Capsule(c - d, c + d, 0.5 * size(rng));
}

// The body moved by a small rigid motion: turned by `angle` about axis w through p, then moved by t.
PlacedBody Moved(PlacedBody b, const Eigen::Vector3d& p, const Eigen::Vector3d& w, double angle,
                 const Eigen::Vector3d& t) {
  Eigen::Isometry3d M = At(p + t) * Eigen::AngleAxisd(angle, w) * At(-p);
  b.X_WB = M * b.X_WB;
  return b;
}

struct Tally {
  int apart = 0, overlapping = 0;
  double worst_gjk = 0.0, worst_slope = 0.0;
};

// One random pair: where they are apart, the distance is attained (the body's point is on the
// body, the shape's point p_body − distance·normal on the shape, by FCL's own point distances), it
// is the least (FCL's GJK finds none smaller), FCL sees no collision, and the distance's slope
// along random motions of the body is normal · (the motion of p_body). Overlapping: FCL sees a
// collision. A cylinder against a box is a lower bound: only "least" and "no collision" hold.
void CheckPair(const PlacedBody& body, const ObjectShape& shape, const std::string& what,
               std::mt19937_64& rng, Tally& tally) {
  const BodyApproach got = BodyDistance(body, shape);
  const Object fcl_body = FclBody(body), fcl_shape = FclShape(shape);
  ASSERT_NEAR(got.normal.norm(), 1.0, 1e-12) << what;
  if (got.distance > 1e-4) {
    ++tally.apart;
    const double gjk = FclDistance(fcl_body, fcl_shape);
    EXPECT_GE(gjk, got.distance - 1e-9) << what << ": FCL found a closer pair";
    tally.worst_gjk = std::max(tally.worst_gjk, gjk - got.distance);
    EXPECT_FALSE(FclCollide(fcl_body, fcl_shape)) << what;
    if (!got.exact) {
      EXPECT_LE(got.distance, gjk + 1e-9) << what;
      return;
    }
    // FCL's point–cylinder distance is its GJK: within 1e-6 of the surface.
    EXPECT_LT(PointDistance(got.p_body, fcl_body), body.shape == BodyShape::kCylinder ? 1e-6 : 1e-9)
        << what << ": p_body is not on the body";
    EXPECT_LT(PointDistance(got.p_body - got.distance * got.normal, fcl_shape), 1e-9)
        << what << ": the nearest point is not on the shape";
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3d w = Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized();
      const Eigen::Vector3d t = Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized();
      const double h = 1e-6;
      const double up = BodyDistance(Moved(body, got.p_body, w, h, h * t), shape).distance;
      const double down = BodyDistance(Moved(body, got.p_body, w, -h, -h * t), shape).distance;
      const double slope = (up - down) / (2.0 * h);
      tally.worst_slope = std::max(tally.worst_slope, std::abs(slope - got.normal.dot(t)));
      EXPECT_NEAR(slope, got.normal.dot(t), 1e-5) << what << ": motion " << k;
    }
  } else if (got.distance < -1e-4 && got.exact) {
    ++tally.overlapping;
    EXPECT_TRUE(FclCollide(fcl_body, fcl_shape)) << what << ": distance " << got.distance;
  }
}

TEST(BodyDistance, EveryBodyKindAgainstEveryShapeKindAgreesWithFcl) {
  std::mt19937_64 rng(38);
  const char* bodies[] = {"sphere", "box", "cylinder", "capsule"};
  const char* shapes[] = {"sphere", "box", "capsule"};
  for (int b = 0; b < 4; ++b) {
    for (int s = 0; s < 3; ++s) {
      Tally tally;
      const int cases = 1500;
      for (int i = 0; i < cases; ++i) {
        const PlacedBody body = RandomBody(rng, static_cast<BodyShape>(b));
        const ObjectShape shape = RandomShape(rng, s);
        CheckPair(body, shape,
                  std::string(bodies[b]) + " body, " + shapes[s] + " shape, case " + std::to_string(i), rng,
                  tally);
      }
      std::cout << bodies[b] << " body, " << shapes[s] << " shape: " << tally.apart
                << " apart (FCL's GJK at most " << tally.worst_gjk << " m above, slopes within "
                << tally.worst_slope << "), " << tally.overlapping << " overlapping, of " << cases
                << std::endl;
      EXPECT_GT(tally.apart, 300) << bodies[b] << " / " << shapes[s];
      const bool lower_bound = b == 2 && s == 1;
      if (!lower_bound) {
        EXPECT_GT(tally.overlapping, 40) << bodies[b] << " / " << shapes[s];
      }
    }
  }
}

// Two long flat boxes crossed like a plus sign: no corner of either is inside the other, yet they
// overlap (an edge of each passes through the other); and a cube in a slab wider than itself.
TEST(BodyDistance, CrossedBoxesOverlapWithoutACornerInside) {
  PlacedBody bar;
  bar.shape = BodyShape::kBox;
  bar.size = Eigen::Vector3d(0.2, 0.02, 0.02);
  const ObjectShape cross = ObjectShape::Box(Eigen::Isometry3d::Identity(), Eigen::Vector3d(0.02, 0.2, 0.01));
  const BodyApproach crossed = BodyDistance(bar, cross);
  EXPECT_LT(crossed.distance, -0.004);
  EXPECT_TRUE(FclCollide(FclBody(bar), FclShape(cross)));
  bar.X_WB.translation().z() = 0.0151;  // just above the cross (0.005 + 0.01 = 0.015)
  EXPECT_NEAR(BodyDistance(bar, cross).distance, 1e-4, 1e-12);
  const ObjectShape slab = ObjectShape::Box(Eigen::Isometry3d::Identity(), Eigen::Vector3d(1.0, 1.0, 0.004));
  PlacedBody cube;
  cube.shape = BodyShape::kBox;
  cube.size = Eigen::Vector3d(0.02, 0.02, 0.02);
  // The cube's vertical edges pass through the slab: no point of the cube is deeper in it than the
  // slab's half thickness.
  EXPECT_NEAR(BodyDistance(cube, slab).distance, -0.002, 1e-12);
  cube.X_WB.translation().z() = 0.013;  // 1 mm above it
  const BodyApproach above = BodyDistance(cube, slab);
  EXPECT_NEAR(above.distance, 0.001, 1e-12);
  EXPECT_NEAR(above.normal.z(), 1.0, 1e-12);
}

}  // namespace
}  // namespace grasp
