// The planner's closed-form distances (object.h: a link capsule's centre line to a sphere, a box or
// a capsule of the object) against FCL 0.7, the collision library MoveIt uses, on random poses.
// (FCL's signed distance, libccd's EPA, and its GJK with a tolerance below 1e-6 abort on assertions
// for some of these poses: only its unsigned distance and its collision test are used. Its GJK
// distance of a capsule to a box can be 0.4 mm above the least, where the closed form is exact.)

#include <fcl/geometry/shape/box.h>
#include <fcl/geometry/shape/capsule.h>
#include <fcl/geometry/shape/sphere.h>
#include <fcl/narrowphase/collision.h>
#include <fcl/narrowphase/collision_object.h>
#include <fcl/narrowphase/distance.h>
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <iostream>
#include <memory>
#include <random>

#include "grasp/object.h"
#include "test_util.h"

namespace grasp {
namespace {

// A capsule around segment a–b as FCL places one: along its frame's z, centred.
Eigen::Isometry3d CapsuleFrame(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.translation() = 0.5 * (a + b);
  X.linear() = Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitZ(), b - a).toRotationMatrix();
  return X;
}

fcl::CollisionObject<double> FclShape(const ObjectShape& s) {
  switch (s.kind) {
    case ObjectShape::Kind::kSphere: {
      Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
      X.translation() = s.a;
      return fcl::CollisionObject<double>(std::make_shared<fcl::Sphere<double>>(s.radius), X);
    }
    case ObjectShape::Kind::kBox:
      return fcl::CollisionObject<double>(std::make_shared<fcl::Box<double>>(2.0 * s.half_size), s.X_WB);
    case ObjectShape::Kind::kCapsule:
      break;
  }
  return fcl::CollisionObject<double>(std::make_shared<fcl::Capsule<double>>(s.radius, (s.b - s.a).norm()),
                                      CapsuleFrame(s.a, s.b));
}

ObjectShape RandomShape(std::mt19937_64& rng, int kind) {
  std::uniform_real_distribution<double> u(-1.0, 1.0), size(0.01, 0.08);
  const Eigen::Vector3d c = 0.05 * Eigen::Vector3d(u(rng), u(rng), u(rng));
  if (kind == 0) return ObjectShape::Sphere(c, size(rng));
  if (kind == 1) {
    Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
    X.linear() = testing::RandomRotation(rng);
    X.translation() = c;
    return ObjectShape::Box(X, Eigen::Vector3d(size(rng), size(rng), size(rng)) * 2.0);
  }
  const Eigen::Vector3d d = Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized() * size(rng);
  return ObjectShape::Capsule(c - d, c + d, 0.5 * size(rng));
}

double FclDistance(const fcl::CollisionObject<double>& x, const fcl::CollisionObject<double>& y) {
  fcl::DistanceRequest<double> request;  // unsigned: FCL 0.7's signed distance (libccd's EPA) can abort
  request.gjk_solver_type = fcl::GST_INDEP;
  fcl::DistanceResult<double> result;
  return fcl::distance(&x, &y, request, result);
}

bool FclCollide(const fcl::CollisionObject<double>& x, const fcl::CollisionObject<double>& y) {
  fcl::CollisionRequest<double> request;
  fcl::CollisionResult<double> result;
  return fcl::collide(&x, &y, request, result) > 0;
}

// Apart: the closed form's clearance is attained (FCL's sphere–shape distance, a closed form of its
// own, for a ball of the link's radius at the closed form's centre-line point), and it is the least
// (FCL's GJK on the whole capsule finds no smaller one, and comes within its tolerance of it).
// Overlapping: FCL's collision test says so too.
TEST(FclDistance, ClosedFormsAgreeWithFclOnRandomPoses) {
  std::mt19937_64 rng(2024);
  std::uniform_real_distribution<double> u(-1.0, 1.0), radius(0.004, 0.015), length(0.01, 0.06);
  const char* names[] = {"sphere", "box", "capsule"};
  for (int kind = 0; kind < 3; ++kind) {
    int apart = 0, overlapping = 0;
    double worst_attained = 0.0, worst_gjk = 0.0;
    for (int i = 0; i < 2000; ++i) {
      const ObjectShape shape = RandomShape(rng, kind);
      const Eigen::Vector3d a = 0.12 * Eigen::Vector3d(u(rng), u(rng), u(rng));
      const Eigen::Vector3d b = a + Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized() * length(rng);
      const double r = radius(rng);
      const SegmentApproach closest = SegmentDistance(shape, a, b);
      const double clearance = closest.distance - r;
      const fcl::CollisionObject<double> object = FclShape(shape);
      const fcl::CollisionObject<double> link(std::make_shared<fcl::Capsule<double>>(r, (b - a).norm()),
                                              CapsuleFrame(a, b));
      if (clearance > 1e-4) {
        ++apart;
        Eigen::Isometry3d at = Eigen::Isometry3d::Identity();
        at.translation() = a + closest.s * (b - a);
        const double attained =
            FclDistance(fcl::CollisionObject<double>(std::make_shared<fcl::Sphere<double>>(r), at), object);
        const double gjk = FclDistance(link, object);
        worst_attained = std::max(worst_attained, std::abs(attained - clearance));
        worst_gjk = std::max(worst_gjk, gjk - clearance);
        EXPECT_NEAR(attained, clearance, 1e-9)
            << names[kind] << " case " << i << ": not attained where it says";
        EXPECT_GE(gjk, clearance - 1e-9) << names[kind] << " case " << i << ": FCL found a closer pair";
        // FCL's sphere–shape and capsule–capsule distances are closed forms; its capsule–box one is
        // GJK, seen up to 0.44 mm above the least distance on these poses (both solvers).
        EXPECT_LE(gjk, clearance + (kind == 1 ? 1e-3 : 1e-9)) << names[kind] << " case " << i;
        EXPECT_FALSE(FclCollide(link, object)) << names[kind] << " case " << i;
      } else if (clearance < -1e-4) {
        ++overlapping;
        EXPECT_TRUE(FclCollide(link, object)) << names[kind] << " case " << i << ": clearance " << clearance;
      }
    }
    std::cout << names[kind] << ": " << apart << " apart (attained within " << worst_attained
              << " m, FCL's GJK at most " << worst_gjk << " m above), " << overlapping
              << " overlapping, of 2000" << std::endl;
    EXPECT_GT(apart, 200) << names[kind];
    EXPECT_GT(overlapping, 50) << names[kind];
  }
}

}  // namespace
}  // namespace grasp
