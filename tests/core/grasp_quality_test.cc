// Force closure and the Ferrari–Canny ε on grasps whose answers are known, plus the properties ε
// must have: invariance under a rigid motion of the whole grasp, growth with friction, nesting with
// finer cones, and agreement with an independent estimate (the support function of the primitive
// wrenches over many directions, which is never below ε and approaches it).

#include "grasp/grasp_quality.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <random>
#include <stdexcept>

namespace grasp {
namespace {

// Contacts on a sphere of radius r about `center` at the given unit directions (outward normals).
std::vector<QualityContact> OnSphere(const std::vector<Eigen::Vector3d>& directions, double r = 0.04,
                                     const Eigen::Vector3d& center = Eigen::Vector3d::Zero()) {
  std::vector<QualityContact> contacts;
  for (const Eigen::Vector3d& d : directions) contacts.push_back({center + r * d.normalized(), d.normalized()});
  return contacts;
}

std::vector<QualityContact> ThreeOnTheEquator() {
  std::vector<Eigen::Vector3d> d;
  for (int i = 0; i < 3; ++i) {
    const double a = 2.0 * M_PI * i / 3.0;
    d.emplace_back(std::cos(a), std::sin(a), 0.0);
  }
  return OnSphere(d);
}

std::vector<QualityContact> TwoAntipodal() { return OnSphere({Eigen::Vector3d::UnitX(), -Eigen::Vector3d::UnitX()}); }

GraspQualityOptions WithFriction(double mu) {
  GraspQualityOptions o;
  o.friction = mu;
  return o;
}

TEST(GraspQuality, ThreeContactsOnTheEquatorWithFrictionAreForceClosure) {
  const GraspQuality q = EvaluateGraspQuality(ThreeOnTheEquator(), WithFriction(0.5));
  EXPECT_TRUE(q.force_closure) << q.message;
  EXPECT_GT(q.epsilon, 1e-3);
  EXPECT_EQ(q.primitive_wrenches, 3 * 8);
  EXPECT_NEAR(q.characteristic_length, 0.04, 1e-12);  // the sphere's radius: contacts about their centroid
}

TEST(GraspQuality, FrictionlessContactsAreNotForceClosure) {
  const GraspQuality antipodal = EvaluateGraspQuality(TwoAntipodal(), WithFriction(0.0));
  EXPECT_FALSE(antipodal.force_closure);
  EXPECT_EQ(antipodal.epsilon, 0.0);
  EXPECT_FALSE(antipodal.message.empty());
  // Nor three on the equator: nothing resists a force along the axis.
  EXPECT_FALSE(EvaluateGraspQuality(ThreeOnTheEquator(), WithFriction(0.0)).force_closure);
}

TEST(GraspQuality, TwoAntipodalPointContactsCannotResistATwistButSoftFingersCan) {
  // Point contacts with friction: no moment about the line through them, whatever μ.
  EXPECT_FALSE(EvaluateGraspQuality(TwoAntipodal(), WithFriction(0.8)).force_closure);
  GraspQualityOptions soft = WithFriction(0.8);
  soft.model = ContactModel::kSoftFinger;
  soft.torsional_friction = 0.005;
  const GraspQuality q = EvaluateGraspQuality(TwoAntipodal(), soft);
  EXPECT_TRUE(q.force_closure) << q.message;
  EXPECT_GT(q.epsilon, 0.0);
  EXPECT_EQ(q.primitive_wrenches, 2 * 8 * 2);
}

TEST(GraspQuality, EpsilonIsInvariantUnderARigidMotionOfTheGrasp) {
  const std::vector<QualityContact> grasp = ThreeOnTheEquator();
  const double reference = EvaluateGraspQuality(grasp, WithFriction(0.5)).epsilon;
  std::mt19937 rng(7);
  std::normal_distribution<double> normal;
  for (int trial = 0; trial < 20; ++trial) {
    const Eigen::Quaterniond rotation =
        Eigen::Quaterniond(normal(rng), normal(rng), normal(rng), normal(rng)).normalized();
    const Eigen::Vector3d shift(normal(rng), normal(rng), normal(rng));
    std::vector<QualityContact> moved;
    for (const QualityContact& c : grasp) moved.push_back({rotation * c.position + shift, rotation * c.normal});
    const GraspQuality q = EvaluateGraspQuality(moved, WithFriction(0.5));
    EXPECT_TRUE(q.force_closure);
    EXPECT_NEAR(q.epsilon, reference, 1e-9 * reference) << "trial " << trial;
  }
}

TEST(GraspQuality, EpsilonGrowsWithFriction) {
  double previous = 0.0;
  for (const double mu : {0.2, 0.35, 0.5, 0.7, 1.0}) {
    const GraspQuality q = EvaluateGraspQuality(ThreeOnTheEquator(), WithFriction(mu));
    ASSERT_TRUE(q.force_closure) << "mu " << mu;
    EXPECT_GT(q.epsilon, previous) << "mu " << mu;
    previous = q.epsilon;
  }
}

TEST(GraspQuality, FinerConesContainCoarserOnesSoEpsilonDoesNotShrink) {
  double previous = 0.0;
  for (const int edges : {4, 8, 16, 32}) {
    GraspQualityOptions o = WithFriction(0.5);
    o.cone_edges = edges;
    const double epsilon = EvaluateGraspQuality(ThreeOnTheEquator(), o).epsilon;
    EXPECT_GE(epsilon, previous - 1e-12) << edges << " edges";
    previous = epsilon;
  }
}

// ε is the smallest support-function value h(u) = max_w u·w over unit directions u (for a hull
// holding the origin): sampling directions gives values never below ε, the least of them close.
TEST(GraspQuality, EpsilonAgreesWithTheSupportFunctionOfThePrimitiveWrenches) {
  const std::vector<QualityContact> grasp = OnSphere(
      {Eigen::Vector3d(1, 0.2, 0.1), Eigen::Vector3d(-0.5, 0.9, -0.2), Eigen::Vector3d(-0.4, -0.8, 0.3),
       Eigen::Vector3d(0.1, 0.1, 1.0)},
      0.05, Eigen::Vector3d(0.3, -0.1, 0.2));
  GraspQualityOptions o = WithFriction(0.6);
  const GraspQuality q = EvaluateGraspQuality(grasp, o);
  ASSERT_TRUE(q.force_closure) << q.message;

  // The same primitive wrenches, built here from the documented definition.
  Eigen::Vector3d center = Eigen::Vector3d::Zero();
  for (const QualityContact& c : grasp) center += c.position;
  center /= grasp.size();
  std::vector<Eigen::Matrix<double, 6, 1>> wrenches;
  for (size_t i = 0; i < grasp.size(); ++i) {
    const Eigen::Vector3d n = -grasp[i].normal.normalized();
    // The cone's first edge towards the first other contact (none of these lie on a normal's line).
    const Eigen::Vector3d first = grasp[i == 0 ? 1 : 0].position - grasp[i].position;
    const Eigen::Vector3d u = (first - first.dot(n) * n).normalized();
    const Eigen::Vector3d v = n.cross(u);
    for (int j = 0; j < o.cone_edges; ++j) {
      const double phi = 2.0 * M_PI * j / o.cone_edges;
      const Eigen::Vector3d f = n + o.friction * (std::cos(phi) * u + std::sin(phi) * v);
      Eigen::Matrix<double, 6, 1> w;
      w << f, (grasp[i].position - center).cross(f) / q.characteristic_length;
      wrenches.push_back(w);
    }
  }
  std::mt19937 rng(11);
  std::normal_distribution<double> normal;
  double least = std::numeric_limits<double>::infinity();
  for (int s = 0; s < 200000; ++s) {
    Eigen::Matrix<double, 6, 1> dir;
    for (int k = 0; k < 6; ++k) dir[k] = normal(rng);
    dir.normalize();
    double h = -std::numeric_limits<double>::infinity();
    for (const auto& w : wrenches) h = std::max(h, dir.dot(w));
    EXPECT_GE(h, q.epsilon - 1e-9);
    least = std::min(least, h);
  }
  EXPECT_LT(least, 1.5 * q.epsilon) << "sampled support minimum " << least << " vs epsilon " << q.epsilon;
}

TEST(GraspQuality, BadOptionsAndContactsAreRefused) {
  GraspQualityOptions o;
  o.friction = -0.1;
  EXPECT_THROW((void)EvaluateGraspQuality(ThreeOnTheEquator(), o), std::invalid_argument);
  o = {};
  o.cone_edges = 2;
  EXPECT_THROW((void)EvaluateGraspQuality(ThreeOnTheEquator(), o), std::invalid_argument);
  o = {};
  o.characteristic_length = std::nan("");
  EXPECT_THROW((void)EvaluateGraspQuality(ThreeOnTheEquator(), o), std::invalid_argument);
  o = {};
  o.cone_edges = 64;
  o.model = ContactModel::kSoftFinger;  // 3 x 64 x 2 = 384 wrenches
  EXPECT_THROW((void)EvaluateGraspQuality(ThreeOnTheEquator(), o), std::invalid_argument);
  std::vector<QualityContact> zero = ThreeOnTheEquator();
  zero[1].normal.setZero();
  EXPECT_THROW((void)EvaluateGraspQuality(zero, {}), std::invalid_argument);
  EXPECT_FALSE(EvaluateGraspQuality({}, {}).force_closure);
}

}  // namespace
}  // namespace grasp
