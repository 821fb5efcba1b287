// PlanOptions::palm_region and PlanOptions::approach: the palm origin kept in a box and the palm's
// approach axis in a cone, on every NLP back end, against optima derived by hand (the Cartesian
// hand) and against feasible poses known in advance (the random cases' own palm).

#include <gtest/gtest.h>

#include <functional>
#include <random>

#include "grasp/builtin_hands.h"
#include "grasp/dexterity.h"
#include "grasp/kinematics.h"
#include "grasp/planner.h"
#include "grasp/urdf_loader.h"
#include "sanitized.h"
#include "test_util.h"

namespace grasp {
namespace {

const Solver kNlpSolvers[] = {Solver::kAuto, Solver::kIpopt, Solver::kSlsqp, Solver::kInteriorPoint};

// How far p lies outside the box (m; 0 inside): computed here, not by the planner.
double Outside(const PalmRegion& r, const Eigen::Vector3d& p) {
  double worst = 0.0;
  for (int a = 0; a < 3; ++a) worst = std::max({worst, r.lower[a] - p[a], p[a] - r.upper[a]});
  return worst;
}

// The angle between the palm's approach axis (palm frame F) at X_WL and the cone's direction.
double ApproachAngleOf(const HandModel& hand, const ApproachCone& cone, const Eigen::Isometry3d& X_WL) {
  const Eigen::Vector3d axis_W = X_WL.linear() * hand.X_LF().linear() * cone.palm_axis.normalized();
  return std::acos(std::clamp(axis_W.dot(cone.direction.normalized()), -1.0, 1.0));
}

// Fingertips on their contacts by forward kinematics, joints within limits.
void ExpectOnContactsWithinLimits(const HandModel& hand, const PlanRequest& request, const PlanResult& r) {
  for (const ContactPoint& c : request.contacts) {
    const Eigen::Vector3d tip = r.X_WL * FingertipPosition(hand, hand.FindFinger(c.finger), r.theta);
    EXPECT_LE((tip - c.p_WC).norm(), kContactTolerance) << c.finger;
  }
  EXPECT_TRUE(WithinLimits(hand, r.theta));
  EXPECT_DOUBLE_EQ(r.dexterity, HandDexterity(hand, r.theta));
}

// The Cartesian hand (test_util.h) with contacts at (∓b, 0, h) and the palm orientation the
// identity: finger f's joints are d_f = C_f − p − root_f, so DXT = 1 − max(|a − b| + |p_x|, |p_y|,
// |p_z − h|)/0.05, and the optimum within a box is the box's point that makes the max least.
TEST(PalmRegion, CartesianHandOptimumIsTheDerivedOneOnEveryNlpBackEnd) {
  const double a = 0.03, b = 0.035, h = 0.1;
  const HandModelPtr hand = testing::CartesianHand(a);
  PlanRequest request;
  request.contacts = {{"left", Eigen::Vector3d(-b, 0, h), {}}, {"right", Eigen::Vector3d(b, 0, h), {}}};
  request.human->X_WH.translation() = Eigen::Vector3d(0.02, -0.03, h + 0.04);
  request.options.scale = 1.0;
  struct Box {
    PalmRegion region;
    double dexterity;  // derived: 1 − max(|a − b| + |p_x|, |p_y|, |p_z − h|)/0.05 at the best box point
  };
  const Box boxes[] = {
      // Without the box the optimum is p_x = 0 (DXT 0.9); here p_x ≥ 0.01: 1 − 0.015/0.05.
      {{Eigen::Vector3d(0.01, -0.05, 0.0), Eigen::Vector3d(0.03, 0.05, 0.2)}, 0.7},
      // ... and p_z ≥ h + 0.02 as well: 1 − max(0.015, 0.02)/0.05.
      {{Eigen::Vector3d(0.01, -0.05, h + 0.02), Eigen::Vector3d(0.03, 0.05, 0.2)}, 0.6},
      // p_x ≤ −0.004 and p_y ≥ 0.012: 1 − max(0.009, 0.012)/0.05.
      {{Eigen::Vector3d(-0.02, 0.012, 0.05), Eigen::Vector3d(-0.004, 0.03, 0.15)}, 0.76},
  };
  for (const Box& box : boxes) {
    for (const Solver solver : kNlpSolvers) {
      SCOPED_TRACE(ToString(solver));
      PlanRequest r = request;
      r.options.solver = solver;
      r.options.palm_region = box.region;
      const PlanResult result = PlanGrasp(*hand, r);
      EXPECT_EQ(result.status, PlanStatus::kOptimal) << result.message;
      EXPECT_LE(Outside(box.region, result.X_WL.translation()), kRegionTolerance)
          << result.X_WL.translation().transpose();
      EXPECT_NEAR(result.dexterity, box.dexterity, 1e-6) << result.message;
      ExpectOnContactsWithinLimits(*hand, r, result);
      EXPECT_NE(result.message.find("inside options.palm_region"), std::string::npos) << result.message;
    }
  }
}

// Random reachable cases on bh3 and on two generated hands (not tuned on): today's answer p*; a box
// around the case's own palm (which reaches every contact within limits at the human palm's
// orientation, so the box is feasible) that excludes p*; every NLP back end must answer inside it,
// on the contacts, within limits.
TEST(PalmRegion, ARegionExcludingTodaysAnswerGivesAnAnswerInsideItOnEveryNlpBackEnd) {
  std::vector<HandModelPtr> hands = {MakeBh3Hand()};
  for (const std::uint64_t seed : {41u, 42u}) {
    testing::GeneratedHandSpec spec;
    spec.seed = seed;
    spec.fingers = seed == 41u ? 3 : 4;
    hands.push_back(LoadHand(testing::GeneratedHand(spec)));
  }
  const int cases = testing::kSanitized ? 2 : 8;
  for (const HandModelPtr& hand : hands) {
    std::mt19937_64 rng(1234);
    int tried = 0, optimal = 0, answers = 0;
    for (int i = 0; i < 4 * cases && tried < cases; ++i) {
      testing::RandomCase c = testing::MakeRandomCase(*hand, rng, 0.03);
      const PlanResult today = PlanGrasp(*hand, c.request);
      if (today.status != PlanStatus::kOptimal) continue;
      const Eigen::Vector3d gap = today.X_WL.translation() - c.X_WL.translation();
      if (gap.cwiseAbs().maxCoeff() < 0.004) continue;  // today's answer is the case's own palm
      ++tried;
      // Half-size: half the largest gap (so p* is outside along that axis), at most 20 mm.
      const double half = std::min(0.5 * gap.cwiseAbs().maxCoeff(), 0.02);
      PalmRegion region{c.X_WL.translation() - Eigen::Vector3d::Constant(half),
                        c.X_WL.translation() + Eigen::Vector3d::Constant(half)};
      ASSERT_GT(Outside(region, today.X_WL.translation()), 0.0);
      for (const Solver solver : kNlpSolvers) {
        SCOPED_TRACE(hand->id() + " case " + std::to_string(i) + " " + std::string(ToString(solver)));
        PlanRequest r = c.request;
        r.options.solver = solver;
        r.options.palm_region = region;
        const PlanResult result = PlanGrasp(*hand, r);
        ++answers;
        EXPECT_LE(Outside(region, result.X_WL.translation()), kRegionTolerance) << result.message;
        EXPECT_NE(result.status, PlanStatus::kUnreachable) << result.message;
        if (result.status == PlanStatus::kOptimal) {
          ++optimal;
          ExpectOnContactsWithinLimits(*hand, r, result);
        }
      }
    }
    std::printf("[ palm region ] %s: %d cases, %d of %d answers OPTIMAL inside the box\n", hand->id().c_str(), tried,
                optimal, answers);
    EXPECT_GE(tried, cases / 2) << hand->id();
    EXPECT_GE(optimal, answers - 1) << hand->id();
  }
}

TEST(PalmRegion, ARegionFromWhichTheContactsCannotBeReachedAnswersUnreachableNamingIt) {
  const HandModelPtr hand = MakeBh3Hand();
  std::mt19937_64 rng(5);
  const testing::RandomCase c = testing::MakeRandomCase(*hand, rng);
  // 0.5 m above the case's palm: no 10 cm finger reaches the contacts from there.
  const Eigen::Vector3d far = c.X_WL.translation() + Eigen::Vector3d(0, 0, 0.5);
  const PalmRegion region{far - Eigen::Vector3d::Constant(0.02), far + Eigen::Vector3d::Constant(0.02)};
  for (const Solver solver : kNlpSolvers) {
    SCOPED_TRACE(ToString(solver));
    PlanRequest r = c.request;
    r.options.solver = solver;
    r.options.palm_region = region;
    const PlanResult result = PlanGrasp(*hand, r);
    EXPECT_EQ(result.status, PlanStatus::kUnreachable) << result.message;
    EXPECT_NE(result.message.find("options.palm_region"), std::string::npos) << result.message;
    EXPECT_LE(Outside(region, result.X_WL.translation()), kRegionTolerance) << result.message;
    EXPECT_TRUE(result.alternatives.empty());
    EXPECT_FALSE(result.pre_grasp.has_value());
  }
}

TEST(PalmRegion, ABoxAroundEverythingChangesNoAnswer) {
  const HandModelPtr hand = MakeBh3PaperHand();
  const PlanRequest request = testing::PaperScenario();
  for (const Solver solver : kNlpSolvers) {
    SCOPED_TRACE(ToString(solver));
    PlanRequest r = request;
    r.options.solver = solver;
    const PlanResult without = PlanGrasp(*hand, r);
    r.options.palm_region = PalmRegion{Eigen::Vector3d::Constant(-5.0), Eigen::Vector3d::Constant(5.0)};
    const PlanResult with = PlanGrasp(*hand, r);
    EXPECT_EQ(with.status, without.status);
    EXPECT_NEAR(with.dexterity, without.dexterity, 1e-6);
    EXPECT_LT((with.X_WL.translation() - without.X_WL.translation()).norm(), 1e-5);
  }
}

// The approach cone with the orientation free (bh3 and a generated hand): random cases whose human
// palm is turned 0.6 rad
// from the case's own palm (so the case's palm, which reaches every contact, lies within the 1.5 rad
// bound); the cone is centred on the case palm's approach axis and excludes the axis of today's
// free answer. Every NLP back end answers inside the cone, on the contacts, within limits.
TEST(ApproachCone, AConeExcludingTodaysAxisGivesAnAnswerInsideItOnEveryNlpBackEnd) {
  testing::GeneratedHandSpec spec;
  spec.seed = 43;
  spec.fingers = 3;
  for (const HandModelPtr& hand : {MakeBh3Hand(), LoadHand(testing::GeneratedHand(spec))}) {
    std::mt19937_64 rng(77);
    const int cases = testing::kSanitized ? 2 : 6;
    int tried = 0, optimal = 0, answers = 0;
    for (int i = 0; i < 6 * cases && tried < cases; ++i) {
      testing::RandomCase c = testing::MakeRandomCase(*hand, rng, 0.01);
      const Eigen::Vector3d turn_axis = testing::RandomRotation(rng).col(0);
      // Turn the human palm about its own origin.
      Eigen::Isometry3d turn = Eigen::Isometry3d::Identity();
      turn.linear() = Eigen::AngleAxisd(0.6, turn_axis).toRotationMatrix();
      const Eigen::Vector3d pivot = c.request.human->X_WH.translation();
      c.request.human->X_WH = Eigen::Translation3d(pivot) * turn * Eigen::Translation3d(-pivot) * c.request.human->X_WH;
      c.request.options.orientation = Orientation::kFree;
      c.request.options.max_orientation_change = 1.5;
      const PlanResult today = PlanGrasp(*hand, c.request);
      if (today.status != PlanStatus::kOptimal) continue;
      ApproachCone cone;
      cone.direction = c.X_WL.linear() * hand->X_LF().linear() * Eigen::Vector3d::UnitZ();
      const double today_angle = ApproachAngleOf(*hand, cone, today.X_WL);
      if (today_angle < 0.1) continue;  // today's axis is the case's own
      ++tried;
      cone.max_angle = 0.5 * today_angle;
      for (const Solver solver : kNlpSolvers) {
        SCOPED_TRACE(hand->id() + " case " + std::to_string(i) + " " + std::string(ToString(solver)));
        PlanRequest r = c.request;
        r.options.solver = solver;
        r.options.approach = cone;
        const PlanResult result = PlanGrasp(*hand, r);
        ++answers;
        EXPECT_LE(ApproachAngleOf(*hand, cone, result.X_WL), cone.max_angle + kRegionTolerance) << result.message;
        EXPECT_NE(result.status, PlanStatus::kUnreachable) << result.message;
        if (result.status == PlanStatus::kOptimal) {
          ++optimal;
          ExpectOnContactsWithinLimits(*hand, r, result);
          EXPECT_LE(result.orientation_change, 1.5 + 1e-9);
        } else {
          std::printf("[ approach cone ] %s case %d %s: %s\n", hand->id().c_str(), i,
                      std::string(ToString(solver)).c_str(), result.message.c_str());
        }
      }
    }
    std::printf("[ approach cone ] %s: %d cases, %d of %d answers OPTIMAL inside the cone\n", hand->id().c_str(),
                tried, optimal, answers);
    EXPECT_GE(tried, cases / 2) << hand->id();
    EXPECT_GE(optimal, answers - 1) << hand->id();
  }
}

// With the orientation fixed the axis is the human palm's: a cone that holds it changes nothing, one
// that excludes it answers UNREACHABLE naming the cone.
TEST(ApproachCone, WithTheOrientationFixedTheHumanPalmsAxisDecides) {
  const HandModelPtr hand = MakeBh3PaperHand();
  PlanRequest request = testing::PaperScenario();
  const PlanResult without = PlanGrasp(*hand, request);
  ApproachCone cone;
  cone.direction = without.X_WL.linear() * hand->X_LF().linear() * Eigen::Vector3d::UnitZ();
  cone.max_angle = 0.05;
  request.options.approach = cone;
  const PlanResult inside = PlanGrasp(*hand, request);
  EXPECT_EQ(inside.status, PlanStatus::kOptimal) << inside.message;
  EXPECT_NEAR(inside.dexterity, without.dexterity, 1e-9);
  // A cone the fixed orientation misses: a contradiction in the request, refused before any search
  // (it once answered UNREACHABLE though every finger reached).
  cone.direction = Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitX()) * cone.direction;
  cone.max_angle = 0.2;
  request.options.approach = cone;
  try {
    (void)PlanGrasp(*hand, request);
    ADD_FAILURE() << "a cone the fixed orientation misses was accepted";
  } catch (const std::invalid_argument& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("options.approach: the palm's approach axis at the human palm's orientation is 0.3 rad"),
              std::string::npos) << what;
    EXPECT_NE(what.find("with the orientation fixed"), std::string::npos) << what;
  }
  // Free within 0.05 rad: still beyond the cone's reach (0.3 > 0.2 + 0.05), refused; within 0.2 rad
  // it can be met, and is.
  request.options.orientation = Orientation::kFree;
  request.options.max_orientation_change = 0.05;
  EXPECT_THROW((void)PlanGrasp(*hand, request), std::invalid_argument);
  request.options.max_orientation_change = 0.2;
  const PlanResult turned = PlanGrasp(*hand, request);
  EXPECT_EQ(turned.status, PlanStatus::kOptimal) << turned.message;
  EXPECT_LE(ApproachAngleOf(*hand, cone, turned.X_WL), cone.max_angle + kRegionTolerance) << turned.message;
}

// The pre-grasp withdraws against the axis the cone holds (the way the hand came in), not from the
// contacts' centroid (which with the palm turned by the cone was ~90° off): with no object every
// direction is clear, so exactly −axis.
TEST(ApproachCone, ThePreGraspWithdrawsAgainstTheConesAxis) {
  const HandModelPtr hand = MakeBh3Hand();
  PlanRequest request = testing::PaperScenario();
  request.options.orientation = Orientation::kFree;
  request.options.max_orientation_change = 3.0;
  ApproachCone cone;
  cone.direction = Eigen::Vector3d::UnitX();
  cone.max_angle = 0.3;
  request.options.approach = cone;
  request.options.pre_grasp_distance = 0.03;
  const PlanResult r = PlanGrasp(*hand, request);
  ASSERT_EQ(r.status, PlanStatus::kOptimal) << r.message;
  ASSERT_TRUE(r.pre_grasp.has_value());
  const Eigen::Vector3d axis_W = r.X_WL.linear() * hand->X_LF().linear() * cone.palm_axis;
  EXPECT_LT((r.pre_grasp->approach_direction + axis_W).norm(), 1e-9);
  EXPECT_LE(std::acos(std::clamp(-r.pre_grasp->approach_direction.dot(cone.direction), -1.0, 1.0)),
            cone.max_angle + kRegionTolerance);
  EXPECT_TRUE(r.pre_grasp->approach_clear);
}

// Where only postures outside the limits reach the contacts: a palm region or cone that holds the
// palm on its boundary is what keeps them from within limits (UNREACHABLE, as PlanOptions
// promises: not reachable from inside); one that does not bind leaves LIMITS_VIOLATED.
TEST(PalmRegion, ReachedOnlyOutsideTheLimitsFromInsideIsUnreachable) {
  // The Cartesian hand with contacts 20 cm apart: reached only with |d_x| = 0.07 > 0.05, the best
  // at p_x = 0 (DXT −0.4).
  const HandModelPtr hand = testing::CartesianHand(0.03);
  PlanRequest request;
  request.contacts = {{"left", Eigen::Vector3d(-0.10, 0, 0.1), {}}, {"right", Eigen::Vector3d(0.10, 0, 0.1), {}}};
  request.human->X_WH.translation() = Eigen::Vector3d(0.02, -0.03, 0.14);
  request.options.scale = 1.0;
  request.options.palm_region = PalmRegion{Eigen::Vector3d::Constant(-1.0), Eigen::Vector3d::Constant(1.0)};
  const PlanResult loose = PlanGrasp(*hand, request);
  EXPECT_EQ(loose.status, PlanStatus::kLimitsViolated) << loose.message;
  EXPECT_NEAR(loose.dexterity, -0.4, 1e-6);
  request.options.palm_region = PalmRegion{Eigen::Vector3d(0.02, -0.01, 0.09), Eigen::Vector3d(0.04, 0.01, 0.11)};
  const PlanResult binding = PlanGrasp(*hand, request);
  EXPECT_EQ(binding.status, PlanStatus::kUnreachable) << binding.message;
  for (const FingerOutcome& f : binding.fingers) EXPECT_TRUE(f.reached) << binding.message;
  EXPECT_NEAR(binding.X_WL.translation().x(), 0.02, 1e-5) << binding.message;  // on the box's face
  EXPECT_NE(binding.message.find("not reachable within the joint limits with the palm origin inside "
                                 "options.palm_region (0.02, -0.01, 0.09) to (0.04, 0.01, 0.11)"),
            std::string::npos)
      << binding.message;
}

// Messages read as sentences: parts joined by "; ", items by ", ", points as "(x, y, z)"; no ";;",
// no Eigen padding.
TEST(PalmRegion, MessagesHaveNoDoubledSeparatorsOrPaddedVectors) {
  const HandModelPtr hand = MakeBh3Hand();
  PlanRequest request = testing::PaperScenario();
  request.options.palm_region = PalmRegion{Eigen::Vector3d::Constant(0.1), Eigen::Vector3d::Constant(0.2)};
  const PlanResult r = PlanGrasp(*hand, request);
  EXPECT_EQ(r.status, PlanStatus::kUnreachable) << r.message;
  EXPECT_EQ(r.message.find(";;"), std::string::npos) << r.message;
  EXPECT_EQ(r.message.find("  "), std::string::npos) << r.message;
  EXPECT_EQ(r.message.find(";,"), std::string::npos) << r.message;
  EXPECT_NE(r.message.find("(closest fingertip point ("), std::string::npos) << r.message;
  EXPECT_NE(r.message.find("outside limits: "), std::string::npos) << r.message;
}

TEST(PalmRegion, BadRegionsAndConesAreRejectedNamingTheField) {
  const HandModelPtr hand = MakeBh3PaperHand();
  const PlanRequest base = testing::PaperScenario();
  const auto error = [&](const std::function<void(PlanOptions&)>& change) {
    PlanRequest r = base;
    change(r.options);
    return testing::PlanError(*hand, r);
  };
  const PalmRegion good{Eigen::Vector3d::Constant(-1.0), Eigen::Vector3d::Constant(1.0)};
  ApproachCone cone;
  cone.max_angle = 0.5;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_NE(error([&](PlanOptions& o) {
              o.palm_region = good;
              o.solver = Solver::kPenalty;
            }).find("options.palm_region: needs an NLP solver: SOLVER_PENALTY"),
            std::string::npos);
  EXPECT_NE(error([&](PlanOptions& o) {
              o.approach = cone;
              o.solver = Solver::kPenalty;
            }).find("options.approach: needs an NLP solver: SOLVER_PENALTY"),
            std::string::npos);
  EXPECT_NE(error([&](PlanOptions& o) { o.palm_region = PalmRegion{Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 0, 1)}; })
                .find("options.palm_region.upper.y: must exceed lower.y"),
            std::string::npos);
  EXPECT_NE(error([&](PlanOptions& o) { o.palm_region = PalmRegion{Eigen::Vector3d(0, 0, 2), Eigen::Vector3d(1, 1, 1)}; })
                .find("options.palm_region.upper.z: must exceed lower.z"),
            std::string::npos);
  EXPECT_NE(error([&](PlanOptions& o) { o.palm_region = PalmRegion{Eigen::Vector3d(nan, 0, 0), Eigen::Vector3d(1, 1, 1)}; })
                .find("options.palm_region.lower.x: not finite"),
            std::string::npos);
  for (const double angle : {0.0, -0.1, 3.2, nan}) {
    EXPECT_NE(error([&](PlanOptions& o) {
                o.approach = cone;
                o.approach->max_angle = angle;
              }).find("options.approach.max_angle"),
              std::string::npos)
        << angle;
  }
  EXPECT_NE(error([&](PlanOptions& o) {
              o.approach = cone;
              o.approach->direction = Eigen::Vector3d::Zero();
            }).find("options.approach.direction"),
            std::string::npos);
  EXPECT_NE(error([&](PlanOptions& o) {
              o.approach = cone;
              o.approach->palm_axis = Eigen::Vector3d(nan, 0, 1);
            }).find("options.approach.palm_axis"),
            std::string::npos);
  // A cone the fixed orientation misses (the paper palm's axis is 1.5708 rad from +z): refused.
  EXPECT_NE(error([&](PlanOptions& o) {
              o.palm_region = good;
              o.approach = cone;
            }).find("options.approach: the palm's approach axis at the human palm's orientation is 1.5708 rad"),
            std::string::npos);
  EXPECT_EQ(error([&](PlanOptions& o) {
              o.palm_region = good;
              o.approach = cone;
              o.approach->max_angle = M_PI;
            }),
            "accepted");
}

}  // namespace
}  // namespace grasp
