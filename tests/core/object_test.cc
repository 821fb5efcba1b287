// The object as a planning input (object.h, collision.h): signed distances against brute force,
// and plans that keep every link capsule outside the object, checked with forward kinematics of
// the test's own and point-sampled centre lines.

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <iostream>
#include <limits>
#include <random>

#include "grasp/builtin_hands.h"
#include "grasp/collision.h"
#include "grasp/object.h"
#include "grasp/planner.h"
#include "grasp/validate.h"
#include "object_reference.h"
#include "sanitized.h"
#include "test_util.h"

namespace grasp {
namespace {

using testing::ReferenceClearance;

// Brute force: the signed distance of p to a box by its surface sampled on a grid (spacing h), the
// sign by whether p is inside. Independent of SignedDistance's per-axis formula.
double BoxDistanceBySampling(const ObjectShape& box, const Eigen::Vector3d& p, int n) {
  const Eigen::Vector3d p_B = box.X_WB.inverse() * p;
  double best = std::numeric_limits<double>::infinity();
  for (int axis = 0; axis < 3; ++axis) {
    const int u = (axis + 1) % 3, v = (axis + 2) % 3;
    for (const double side : {-1.0, 1.0}) {
      for (int i = 0; i <= n; ++i) {
        for (int j = 0; j <= n; ++j) {
          Eigen::Vector3d q;
          q[axis] = side * box.half_size[axis];
          q[u] = box.half_size[u] * (2.0 * i / n - 1.0);
          q[v] = box.half_size[v] * (2.0 * j / n - 1.0);
          best = std::min(best, (p_B - q).norm());
        }
      }
    }
  }
  const bool inside = (p_B.cwiseAbs().array() < box.half_size.array()).all();
  return inside ? -best : best;
}

TEST(ObjectGeometry, SignedDistancesAgreeWithBruteForce) {
  std::mt19937_64 rng(31);
  std::uniform_real_distribution<double> u(-0.15, 0.15);
  Eigen::Isometry3d X_WB = Eigen::Isometry3d::Identity();
  X_WB.linear() = testing::RandomRotation(rng);
  X_WB.translation() << 0.01, -0.02, 0.03;
  const ObjectShape box = ObjectShape::Box(X_WB, Eigen::Vector3d(0.08, 0.05, 0.12));
  const ObjectShape sphere = ObjectShape::Sphere(Eigen::Vector3d(0.02, 0.0, -0.01), 0.05);
  const Eigen::Vector3d a(-0.05, 0.02, 0.0), b(0.06, -0.03, 0.04);
  const ObjectShape capsule = ObjectShape::Capsule(a, b, 0.02);
  constexpr int kGrid = 200;  // surface spacing ≤ 0.6 mm: the brute force is that close
  for (int i = 0; i < 300; ++i) {
    const Eigen::Vector3d p(u(rng), u(rng), u(rng));
    Eigen::Vector3d g;
    const double d_box = SignedDistance(box, p, &g);
    EXPECT_NEAR(d_box, BoxDistanceBySampling(box, p, kGrid), 0.12 / kGrid) << p.transpose();
    EXPECT_NEAR(g.norm(), 1.0, 1e-12);
    // The gradient points to where the distance grows at unit rate (outside) or at all (inside).
    EXPECT_NEAR(SignedDistance(box, p + 1e-7 * g), d_box + 1e-7, d_box > 0 ? 1e-12 : 1e-7);
    EXPECT_NEAR(SignedDistance(sphere, p), (p - sphere.a).norm() - 0.05, 1e-15);
    double axis = std::numeric_limits<double>::infinity();
    for (int k = 0; k <= 20000; ++k) axis = std::min(axis, (p - (a + (k / 20000.0) * (b - a))).norm());
    EXPECT_NEAR(SignedDistance(capsule, p), axis - 0.02, 1e-5);
  }
}

// A segment's closest approach is the least signed distance over its points (sampled 10^4 times),
// never more, and the reported point has it.
TEST(ObjectGeometry, SegmentApproachIsTheLeastOverTheSegment) {
  std::mt19937_64 rng(37);
  std::uniform_real_distribution<double> u(-0.12, 0.12);
  Eigen::Isometry3d X_WB = Eigen::Isometry3d::Identity();
  X_WB.linear() = testing::RandomRotation(rng);
  const std::vector<ObjectShape> shapes = {
      ObjectShape::Sphere(Eigen::Vector3d(0.0, 0.01, 0.0), 0.04), ObjectShape::Box(X_WB, Eigen::Vector3d(0.06, 0.1, 0.04)),
      ObjectShape::Capsule(Eigen::Vector3d(-0.03, 0.0, 0.0), Eigen::Vector3d(0.05, 0.02, -0.01), 0.015)};
  for (const ObjectShape& shape : shapes) {
    for (int i = 0; i < 200; ++i) {
      const Eigen::Vector3d a(u(rng), u(rng), u(rng)), b(u(rng), u(rng), u(rng));
      const SegmentApproach hit = SegmentDistance(shape, a, b);
      double sampled = std::numeric_limits<double>::infinity();
      for (int k = 0; k <= 10000; ++k) sampled = std::min(sampled, SignedDistance(shape, a + (k / 1e4) * (b - a)));
      EXPECT_LE(hit.distance, sampled + 1e-12);
      EXPECT_GE(hit.distance, sampled - (b - a).norm() / 1e4);  // the samples' spacing, distance being 1-Lipschitz
      EXPECT_NEAR(SignedDistance(shape, a + hit.s * (b - a)), hit.distance, 1e-15);
    }
  }
}

// The capsule–shape pass: each capsule's clearance is the least over its checked centre line
// (sampled 10^4 times from the fingers' joint origins and tips) and over the shapes, never more,
// and its nearest point lies on that line with that clearance to the shape it names. Contacting
// fingers leave their tip ends out.
TEST(ObjectGeometry, CapsuleApproachesAreTheLeastOverTheCheckedCentreLines) {
  std::mt19937_64 rng(41);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const HandModelPtr hand = MakeBh3Hand();
  const std::vector<LinkCapsule> capsules = LinkCapsules(*hand);
  Eigen::Isometry3d X_WB = Eigen::Isometry3d::Identity();
  X_WB.linear() = testing::RandomRotation(rng);
  X_WB.translation() << 0.0, 0.08, 0.0;
  GraspObject object;
  object.shapes = {ObjectShape::Sphere(Eigen::Vector3d(0.02, 0.1, 0.03), 0.03),
                   ObjectShape::Box(X_WB, Eigen::Vector3d(0.02, 0.015, 0.03)),
                   ObjectShape::Capsule(Eigen::Vector3d(-0.04, 0.06, 0.0), Eigen::Vector3d(0.03, 0.09, -0.02), 0.01)};
  FingerKinematics fk(*hand);
  for (int trial = 0; trial < 30; ++trial) {
    Eigen::Isometry3d X_WL = Eigen::Isometry3d::Identity();
    X_WL.linear() = Eigen::AngleAxisd(0.3 * u(rng), Eigen::Vector3d(u(rng), u(rng), 1.0).normalized()).toRotationMatrix();
    X_WL.translation() << 0.01 * u(rng), 0.01 * u(rng), 0.01 * u(rng);
    const Eigen::VectorXd theta = hand->JointPositions(hand->MidRangeVariables() + 0.5 * Eigen::VectorXd::NullaryExpr(hand->num_variables(), [&] { return u(rng); }));
    std::vector<bool> contacting(hand->fingers().size());
    for (size_t f = 0; f < contacting.size(); ++f) contacting[f] = u(rng) > 0.0;
    const std::vector<CapsuleApproach> approaches =
        CapsuleApproaches(*hand, capsules, X_WL, theta, object, contacting);
    ASSERT_EQ(approaches.size(), capsules.size());
    for (size_t i = 0; i < capsules.size(); ++i) {
      const LinkCapsule& c = capsules[i];
      const CapsuleApproach& approach = approaches[i];
      ComputeFingerKinematics(*hand, c.finger, theta, fk);
      const Eigen::Vector3d a = X_WL * ChainPoint(fk, c.from), b = X_WL * ChainPoint(fk, c.to);
      const double checked = contacting[c.finger] && c.distal(*hand) ? 1.0 - kTipExemptRadii * c.radius / c.length : 1.0;
      if (checked <= 0.0) {
        EXPECT_EQ(approach.shape, -1);
        continue;
      }
      double sampled = std::numeric_limits<double>::infinity();
      for (int k = 0; k <= 10000; ++k)
        for (const ObjectShape& shape : object.shapes)
          sampled = std::min(sampled, SignedDistance(shape, a + (checked * k / 1e4) * (b - a)) - c.radius);
      EXPECT_LE(approach.clearance, sampled + 1e-12) << "capsule " << i;
      EXPECT_GE(approach.clearance, sampled - checked * c.length / 1e4) << "capsule " << i;
      ASSERT_GE(approach.shape, 0);
      EXPECT_NEAR(SignedDistance(object.shapes[approach.shape], approach.nearest) - c.radius, approach.clearance, 1e-12);
      // On the checked line: its projection onto the line is itself, within that line's part.
      const double s = (approach.nearest - a).dot(b - a) / (b - a).squaredNorm();
      EXPECT_GE(s, -1e-12);
      EXPECT_LE(s, checked + 1e-12) << "capsule " << i;
      EXPECT_LT((a + s * (b - a) - approach.nearest).norm(), 1e-12);
    }
  }
}

PlanRequest PaperWithSphere() {
  PlanRequest r = testing::PaperScenario();
  r.object.shapes.push_back(ObjectShape::Sphere(Eigen::Vector3d(0.0, 0.0, 0.040), 0.040));
  return r;
}

// The case the object was added for: the paper scenario with its 40 mm sphere. Every NLP back end answers OPTIMAL
// with every link centre line at >= 40 mm + link_radius from the sphere's centre (sampled every
// 0.1 mm on the test's own forward kinematics, each fingertip's exempt end left out); the
// object-blind answer has centre-line points inside that (the check can fail), and it is more
// dexterous (the object costs DXT).
TEST(ObjectPlanning, PaperSphereAnswerKeepsEveryLinkOutside) {
  const PlanRequest aware = PaperWithSphere();
  const Eigen::Vector3d centre(0.0, 0.0, 0.040);
  for (const HandModelPtr& hand : {MakeBh3Hand(), MakeBh3PaperHand()}) {
    const testing::SampledClearance blind_clearance = [&] {
      const PlanResult blind = PlanGrasp(*hand, testing::PaperScenario());
      EXPECT_EQ(blind.status, PlanStatus::kOptimal) << blind.message;
      EXPECT_TRUE(blind.clearances.empty());
      const testing::SampledClearance c = ReferenceClearance(*hand, aware, blind.X_WL, blind.theta);
      std::cout << hand->id() << " object-blind: DXT " << blind.dexterity << ", least clearance " << c.least
                << " m at " << c.where.transpose() << "; per finger:";
      std::vector<bool> contacting(hand->fingers().size(), true);
      for (const FingerClearance& f : FingerClearances(*hand, blind.X_WL, blind.theta, aware.object, contacting))
        std::cout << " " << f.clearance;
      std::cout << "\n";
      return c;
    }();
    EXPECT_LT(blind_clearance.least, -1e-3) << hand->id() << ": the object-blind answer penetrates";
    // (Under a sanitizer, the default and Ipopt: the other two take the same rows.)
    const std::vector<Solver> solvers = testing::kSanitized ? std::vector<Solver>{Solver::kAuto, Solver::kIpopt}
                                                            : std::vector<Solver>{Solver::kAuto, Solver::kInteriorPoint,
                                                                                  Solver::kSlsqp, Solver::kIpopt};
    for (Solver solver : solvers) {
      PlanRequest request = aware;
      request.options.solver = solver;
      const PlanResult r = PlanGrasp(*hand, request);
      const std::string what = hand->id() + " " + std::string(ToString(solver)) + ": " + r.message;
      ASSERT_EQ(r.status, PlanStatus::kOptimal) << what;
      const testing::SampledClearance c = ReferenceClearance(*hand, request, r.X_WL, r.theta);
      EXPECT_GE(c.least, -1e-6) << what << "; at " << c.where.transpose();
      // The same with the sphere's centre directly: every checked point ≥ 40 mm + radius.
      for (const auto& [point, radius] : c.points)
        EXPECT_GE((point - centre).norm(), 0.040 + radius - 1e-6) << what << " at " << point.transpose();
      for (const FingerOutcome& f : r.fingers) {
        ASSERT_TRUE(f.clearance.has_value()) << what;
        EXPECT_GE(*f.clearance, -1e-6) << what;
        EXPECT_LE(f.residual, kContactTolerance) << what;
      }
      EXPECT_NEAR(c.least, std::min_element(r.clearances.begin(), r.clearances.end(),
                                            [](const FingerClearance& a, const FingerClearance& b) {
                                              return a.clearance < b.clearance;
                                            })->clearance,
                  2e-5)
          << what << ": the answer's clearance is the sampled one (to the sampling's spacing)";
      std::cout << what << "; per finger:";
      for (const FingerOutcome& f : r.fingers) std::cout << " " << f.name << " " << *f.clearance;
      std::cout << "\n";
    }
  }
}

// Starts stuck against the object are given up (interior_point_solver.cc, kStallIterations) instead
// of running to the iteration limit or a failed line search: on the paper sphere the default's 16
// starts took 1,413 iterations before the rule and take ~500 with it, for the same answer (the
// DXT recorded in README "The object"). Counted, not timed: fewer than 16 × 50.
TEST(ObjectPlanning, StartsStuckAgainstTheObjectAreGivenUp) {
  const HandModelPtr hand = MakeBh3Hand();
  const PlanResult r = PlanGrasp(*hand, PaperWithSphere());
  ASSERT_EQ(r.status, PlanStatus::kOptimal) << r.message;
  EXPECT_NEAR(r.dexterity, 0.248527, 1e-6);
  EXPECT_EQ(r.stats.starts, 16);
  EXPECT_LT(r.stats.iterations, 16 * 50) << "stuck starts ran on";
  std::cout << "paper sphere: " << r.stats.starts << " starts, " << r.stats.iterations << " iterations\n";
}

// The penalty baseline stays object-blind: its answer through the sphere says COLLIDING, names
// the deepest point, and is never OPTIMAL.
TEST(ObjectPlanning, ThePenaltyBaselineIsCheckedNotSteered) {
  PlanRequest request = PaperWithSphere();
  request.options.solver = Solver::kPenalty;
  const HandModelPtr hand = MakeBh3Hand();
  const PlanResult r = PlanGrasp(*hand, request);
  EXPECT_EQ(r.status, PlanStatus::kColliding) << r.message;
  EXPECT_NE(r.message.find("into the object"), std::string::npos) << r.message;
  EXPECT_LT(ReferenceClearance(*hand, request, r.X_WL, r.theta).least, -1e-3);
}

// Contacts that can only be reached through the object: a sphere around the whole hand's reach.
// No posture is clear, so the answer is COLLIDING with the deepest penetration named, on every
// back end, never OPTIMAL; and a required clearance the contacts cannot leave (10 cm from an
// object the fingertips touch) is COLLIDING too.
TEST(ObjectPlanning, ContactsOnlyReachableThroughTheObjectAreColliding) {
  const HandModelPtr hand = MakeBh3Hand();
  PlanRequest swallowed = testing::PaperScenario();
  swallowed.object.shapes.push_back(ObjectShape::Sphere(Eigen::Vector3d(0.0, 0.0, 0.040), 0.3));
  PlanRequest far = PaperWithSphere();
  far.options.object_clearance = 0.1;
  for (PlanRequest* request : {&swallowed, &far}) {
    for (Solver solver : testing::kSanitized ? std::vector<Solver>{Solver::kAuto}
                                             : std::vector<Solver>{Solver::kAuto, Solver::kSlsqp, Solver::kIpopt}) {
      request->options.solver = solver;
      const PlanResult r = PlanGrasp(*hand, *request);
      EXPECT_EQ(r.status, PlanStatus::kColliding) << ToString(solver) << ": " << r.message;
      EXPECT_NE(r.message.find("the object: "), std::string::npos) << r.message;
      EXPECT_LT(ReferenceClearance(*hand, *request, r.X_WL, r.theta).least, request->options.object_clearance - 1e-6);
      for (const FingerOutcome& f : r.fingers) EXPECT_TRUE(f.reached) << r.message;
    }
  }
}

// A required clearance is kept (1 mm on bh3, 2 mm on the paper's BH-3), and costs DXT.
TEST(ObjectPlanning, ARequiredClearanceIsKept) {
  for (const auto& [hand, clearance] : {std::pair{MakeBh3Hand(), 0.001}, std::pair{MakeBh3PaperHand(), 0.002}}) {
    const PlanResult touching = PlanGrasp(*hand, PaperWithSphere());
    PlanRequest request = PaperWithSphere();
    request.options.object_clearance = clearance;
    const PlanResult r = PlanGrasp(*hand, request);
    ASSERT_EQ(r.status, PlanStatus::kOptimal) << hand->id() << ": " << r.message;
    EXPECT_GE(ReferenceClearance(*hand, request, r.X_WL, r.theta).least, clearance - 1e-6) << r.message;
    EXPECT_LT(r.dexterity, touching.dexterity) << r.message;
    std::cout << hand->id() << " clearance " << clearance << ": " << r.message << "\n";
  }
}

// Contacts off the object's surface are named in the message, contacts on it are not; and an
// object without shapes is no object: the same answer, bit for bit, as the request without one.
TEST(ObjectPlanning, ContactsOffTheSurfaceAreNamed) {
  const HandModelPtr hand = MakeBh3Hand();
  PlanRequest request = PaperWithSphere();
  request.object.shapes[0].radius = 0.035;  // the contacts 5 mm outside it
  const PlanResult r = PlanGrasp(*hand, request);
  for (int k = 0; k < 3; ++k)
    EXPECT_NE(r.message.find("warning: contacts[" + std::to_string(k) + "] is 0.005"), std::string::npos)
        << r.message;
  const PlanResult on = PlanGrasp(*hand, PaperWithSphere());
  EXPECT_EQ(on.message.find("warning"), std::string::npos) << on.message;
  PlanRequest empty = PaperWithSphere();
  empty.object.shapes.clear();
  const PlanResult without = PlanGrasp(*hand, testing::PaperScenario());
  const PlanResult with_empty = PlanGrasp(*hand, empty);
  EXPECT_EQ(with_empty.dexterity, without.dexterity);
  EXPECT_EQ(with_empty.q, without.q);
  EXPECT_EQ(with_empty.X_WL.matrix(), without.X_WL.matrix());
  EXPECT_TRUE(with_empty.clearances.empty());
}

// Bad objects are invalid_argument naming the field.
TEST(ObjectPlanning, BadObjectsNameTheField) {
  const HandModelPtr hand = MakeBh3Hand();
  const auto message = [&](const PlanRequest& r) { return testing::PlanError(*hand, r); };
  PlanRequest r = PaperWithSphere();
  r.object.shapes[0].radius = -1.0;
  EXPECT_NE(message(r).find("object.shapes[0].sphere.radius: expected > 0 m"), std::string::npos) << message(r);
  r = PaperWithSphere();
  r.object.shapes.push_back(ObjectShape::Box(Eigen::Isometry3d::Identity(), Eigen::Vector3d(0.1, 0.0, 0.1)));
  EXPECT_NE(message(r).find("object.shapes[1].box.size.y"), std::string::npos) << message(r);
  r = PaperWithSphere();
  r.object.shapes[0].a.x() = std::nan("");
  EXPECT_NE(message(r).find("object.shapes[0].sphere.center.x: not finite"), std::string::npos) << message(r);
  r = PaperWithSphere();
  r.options.object_clearance = -0.001;
  EXPECT_NE(message(r).find("options.object_clearance"), std::string::npos) << message(r);
  r = PaperWithSphere();
  for (int i = 0; i < kMaxObjectShapes; ++i) r.object.shapes.push_back(r.object.shapes[0]);
  EXPECT_NE(message(r).find("object.shapes: at most 16 shapes, got 17"), std::string::npos) << message(r);
  r = PaperWithSphere();
  r.object.shapes.push_back(ObjectShape::Capsule(Eigen::Vector3d::Zero(), Eigen::Vector3d(1500.0, 0, 0), 0.01));
  EXPECT_NE(message(r).find("object.shapes[1].capsule: a segment longer than 1000 m"), std::string::npos)
      << message(r);
  r = PaperWithSphere();
  Eigen::Isometry3d sheared = Eigen::Isometry3d::Identity();
  sheared.linear()(0, 1) = 0.5;
  r.object.shapes.push_back(ObjectShape::Box(sheared, Eigen::Vector3d(0.1, 0.1, 0.1)));
  EXPECT_NE(message(r).find("object.shapes[1].box.pose.orientation: not a rotation"), std::string::npos)
      << message(r);
}

// The object's rule on its own: a sphere or box far from the origin (but within kMaxCoordinate)
// is an object like any other (a sphere's centre is not a capsule's end), a point beyond it is not.
TEST(ObjectPlanning, ObjectRuleMeasuresEachShapeByItsOwnKind) {
  GraspObject far;
  far.shapes.push_back(ObjectShape::Sphere(Eigen::Vector3d(2000.0, 0, 0), 0.05));
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.translation() << 0, -5000.0, 0;
  far.shapes.push_back(ObjectShape::Box(X, Eigen::Vector3d(0.1, 0.2, 0.3)));
  far.shapes.push_back(ObjectShape::Capsule(Eigen::Vector3d(3000, 0, 0), Eigen::Vector3d(3000, 900, 0), 0.01));
  const std::optional<FieldError> none = ObjectError(far);
  EXPECT_FALSE(none.has_value()) << none->what();
  far.shapes[1].X_WB.translation().y() = -2e6;
  const std::optional<FieldError> beyond = ObjectError(far);
  ASSERT_TRUE(beyond.has_value());
  EXPECT_EQ(beyond->field(), "object.shapes[1].box.pose.position.y");
  EXPECT_THROW(ValidateObject(far), FieldError);
}

TEST(ObjectPlanning, GeneratedHandsKeepTheirLinksOutOnRandomCases) {
  int optimal = 0, colliding = 0, total = 0;
  for (std::uint64_t seed = 1; seed <= 4; ++seed) {
    testing::GeneratedHandSpec spec;
    spec.seed = 900 + seed;
    spec.fingers = 3 + static_cast<int>(seed % 3);
    const HandModelPtr hand = LoadHand(testing::GeneratedHand(spec));
    std::mt19937_64 rng(77 + seed);
    const int cases = testing::kSanitized ? 1 : 15;
    for (int i = 0; i < cases; ++i) {
      const testing::RandomCase c = testing::MakeObjectCase(*hand, rng, i % 2 == 0);
      const PlanResult r = PlanGrasp(*hand, c.request);
      ++total;
      if (r.status == PlanStatus::kColliding) {
        ++colliding;
        EXPECT_LT(ReferenceClearance(*hand, c.request, r.X_WL, r.theta).least, -1e-6) << r.message;
      }
      if (r.status != PlanStatus::kOptimal) continue;
      ++optimal;
      EXPECT_GE(ReferenceClearance(*hand, c.request, r.X_WL, r.theta).least, -1e-6) << r.message;
    }
  }
  std::cout << total << " cases: " << optimal << " OPTIMAL, " << colliding << " COLLIDING\n";
  if (!testing::kSanitized) {  // (a sanitizer runs 4 cases: too few to count)
    EXPECT_GT(optimal, total / 4);
  }
}

// Contacts off the object's surface are named in the message, and which side: a sphere that
// swallows them (radius 0.2 m about their centre, 0.04 m from each) says they are inside, 0.16 m
// below its surface, not merely "0.16 m from the surface"; one beside them says outside.
TEST(ObjectPlanning, ContactsOffTheSurfaceAreSaidInsideOrOutside) {
  const HandModelPtr hand = MakeBh3Hand();
  PlanRequest inside = testing::PaperScenario();
  inside.object.shapes.push_back(ObjectShape::Sphere(Eigen::Vector3d(0.0, 0.0, 0.040), 0.2));
  const PlanResult swallowed = PlanGrasp(*hand, inside);
  for (int k = 0; k < 3; ++k)
    EXPECT_NE(swallowed.message.find("contacts[" + std::to_string(k) + "] is inside the object, 0.16 m below its surface"),
              std::string::npos)
        << swallowed.message;
  PlanRequest beside = testing::PaperScenario();
  beside.object.shapes.push_back(ObjectShape::Sphere(Eigen::Vector3d(0.0, 0.0, 0.040), 0.03));
  const PlanResult apart = PlanGrasp(*hand, beside);
  EXPECT_NE(apart.message.find("contacts[0] is 0.01 m outside the object"), std::string::npos) << apart.message;
}

}  // namespace
}  // namespace grasp
