#include "grasp/kinematics.h"

#include <gtest/gtest.h>

#include <random>

#include "grasp/builtin_hands.h"
#include "grasp/inverse_kinematics.h"
#include "grasp/urdf_loader.h"
#include "test_util.h"

namespace grasp {
namespace {

constexpr double kDeg = M_PI / 180.0;

Eigen::VectorXd Theta(const HandModel& hand, std::initializer_list<std::pair<const char*, double>> values) {
  Eigen::VectorXd theta = Eigen::VectorXd::Zero(hand.num_joints());
  for (const auto& [name, value] : values) theta[hand.FindJoint(name)] = value;
  return theta;
}

TEST(Kinematics, Bh3FingertipsAtHandComputedPoses) {
  const HandModelPtr hand = MakeBh3Hand();
  const int thumb = hand->FindFinger("thumb");
  const int index = hand->FindFinger("index");
  // Straight fingers point along palm +y from their roots (radius 30 mm, azimuths 90° and 240°).
  EXPECT_TRUE(
      FingertipPosition(*hand, thumb, Theta(*hand, {})).isApprox(Eigen::Vector3d(0, 0.101, 0.030), 1e-12));
  const Eigen::Vector3d index_root(0.030 * std::cos(240 * kDeg), 0.0, 0.030 * std::sin(240 * kDeg));
  EXPECT_TRUE(FingertipPosition(*hand, index, Theta(*hand, {}))
                  .isApprox(index_root + Eigen::Vector3d(0, 0.101, 0), 1e-12));
  // Thumb flexed 90° at the root: the whole finger points inwards (−z).
  EXPECT_TRUE(FingertipPosition(*hand, thumb, Theta(*hand, {{"thumb_flex1", 90 * kDeg}}))
                  .isApprox(Eigen::Vector3d(0, 0, 0.030 - 0.101), 1e-12));
  // Both flexion joints at 90°: proximal link along −z, distal link along −y.
  EXPECT_TRUE(
      FingertipPosition(*hand, thumb, Theta(*hand, {{"thumb_flex1", 90 * kDeg}, {"thumb_flex2", 90 * kDeg}}))
          .isApprox(Eigen::Vector3d(0, -0.045, 0.030 - 0.056), 1e-12));
  // The lateral joint turns the straight thumb about its radial axis (+z).
  EXPECT_TRUE(FingertipPosition(*hand, thumb, Theta(*hand, {{"thumb_lateral", 0.3}}))
                  .isApprox(Eigen::Vector3d(-0.101 * std::sin(0.3), 0.101 * std::cos(0.3), 0.030), 1e-12));
}

// A hand with every feature the kinematics must handle: prismatic joints, a coupled joint in the
// chain, oblique axes and rotated joint frames.
HandModelPtr MixedHand() {
  HandModelSpec s;
  s.id = "mixed";
  s.palm_link = "palm";
  auto joint = [&](const std::string& name, JointType type, int parent, const Eigen::Vector3d& xyz,
                   const Eigen::Vector3d& rpy, const Eigen::Vector3d& axis) {
    Joint j;
    j.name = name;
    j.type = type;
    j.parent = parent;
    j.X_AJ.translation() = xyz;
    j.X_AJ.linear() = (Eigen::AngleAxisd(rpy.z(), Eigen::Vector3d::UnitZ()) *
                       Eigen::AngleAxisd(rpy.y(), Eigen::Vector3d::UnitY()) *
                       Eigen::AngleAxisd(rpy.x(), Eigen::Vector3d::UnitX()))
                          .toRotationMatrix();
    j.axis_J = axis;
    j.lower = -1.0;
    j.upper = 1.2;
    s.joints.push_back(j);
  };
  joint("a", JointType::kRevolute, -1, {0.01, 0.02, 0.0}, {0.1, -0.2, 0.3}, {0.2, 0.3, 1.0});
  joint("b", JointType::kPrismatic, 0, {0.0, 0.03, 0.01}, {0.0, 0.4, 0.0}, {0.0, 1.0, 0.2});
  joint("c", JointType::kRevolute, 1, {0.0, 0.04, 0.0}, {-0.3, 0.0, 0.2}, {1.0, 0.0, 0.1});
  joint("d", JointType::kRevolute, 2, {0.01, 0.03, -0.01}, {0.0, 0.0, 0.0}, {1.0, 0.5, 0.0});
  joint("e", JointType::kPrismatic, 3, {0.0, 0.02, 0.0}, {0.5, 0.0, -0.1}, {0.3, 0.0, 1.0});
  Finger f;
  f.name = "f";
  f.chain = {4};
  f.p_ET = Eigen::Vector3d(0.005, 0.02, -0.003);
  s.fingers.push_back(f);
  s.couplings.push_back({"d", "c", 0.7, 0.1});
  return HandModel::Create(s);
}

// Central differences of p_LT and J_LT against the analytic Jacobian and second derivatives.
void CheckDerivatives(const HandModel& hand, std::mt19937_64& rng, int samples) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  FingerKinematics fk(hand), plus(hand), minus(hand);
  for (int s = 0; s < samples; ++s) {
    Eigen::VectorXd theta(hand.num_joints());
    for (int i = 0; i < theta.size(); ++i) theta[i] = u(rng);
    for (int f = 0; f < static_cast<int>(hand.fingers().size()); ++f) {
      const auto& chain = hand.fingers()[f].chain;
      ComputeFingerKinematics(hand, f, theta, fk);
      const double h = 1e-6;
      for (int c = 0; c < fk.size; ++c) {
        Eigen::VectorXd tp = theta, tm = theta;
        tp[chain[c]] += h;
        tm[chain[c]] -= h;
        ComputeFingerKinematics(hand, f, tp, plus);
        ComputeFingerKinematics(hand, f, tm, minus);
        const Eigen::Vector3d fd = (plus.p_LT - minus.p_LT) / (2 * h);
        EXPECT_LT((fd - fk.J_LT.col(c)).norm(), 1e-8) << hand.id() << " finger " << f << " joint " << c;
        for (int d = 0; d < fk.size; ++d) {
          const Eigen::Vector3d fd2 = (plus.J_LT.col(d) - minus.J_LT.col(d)) / (2 * h);
          EXPECT_LT((fd2 - FingertipSecondDerivative(fk, hand, f, c, d)).norm(), 1e-7)
              << hand.id() << " finger " << f << " joints " << c << "," << d;
        }
      }
      const Eigen::Vector3d lambda(u(rng), u(rng), u(rng));
      Eigen::MatrixXd H(fk.size, fk.size);
      ContractedFingertipHessian(fk, hand, f, lambda, H);
      for (int c = 0; c < fk.size; ++c)
        for (int d = 0; d < fk.size; ++d)
          EXPECT_NEAR(H(c, d), lambda.dot(FingertipSecondDerivative(fk, hand, f, c, d)), 1e-14);
    }
  }
}

TEST(Kinematics, DerivativesMatchCentralDifferencesBh3) {
  std::mt19937_64 rng(1);
  CheckDerivatives(*MakeBh3Hand(), rng, 50);
}

TEST(Kinematics, DerivativesMatchCentralDifferencesPrismaticAndObliqueAxes) {
  std::mt19937_64 rng(2);
  CheckDerivatives(*MixedHand(), rng, 50);
}

TEST(Kinematics, DerivativesMatchCentralDifferencesRealUrdfs) {
  std::mt19937_64 rng(3);
  HandDescription dclaw;
  dclaw.id = "dclaw";
  dclaw.urdf = testing::ReadFile(testing::SharedPath("hands/dclaw_gripper/dclaw_gripper.urdf"));
  dclaw.palm_link = "base_link";
  for (int i = 1; i <= 3; ++i)
    dclaw.fingers.push_back(
        {"f" + std::to_string(i), "link_f" + std::to_string(i) + "_head", Eigen::Vector3d::Zero()});
  CheckDerivatives(*LoadHand(dclaw), rng, 20);
}

// ∂p_LT/∂q against central differences of p_LT(θ(q)) on a hand with a coupled joint (θ_d =
// 0.7 θ_c + 0.1: variable c drives two joints of the chain).
TEST(Kinematics, VariableJacobianMatchesCentralDifferencesOfTheJointMap) {
  const HandModelPtr hand = MixedHand();
  ASSERT_LT(hand->num_variables(), hand->num_joints());
  std::mt19937_64 rng(4);
  std::uniform_real_distribution<double> u(-0.9, 0.9);
  FingerKinematics fk(*hand);
  for (int s = 0; s < 20; ++s) {
    Eigen::VectorXd q(hand->num_variables());
    for (int v = 0; v < q.size(); ++v) q[v] = u(rng);
    ComputeFingerKinematics(*hand, 0, hand->JointPositions(q), fk);
    const Eigen::Matrix3Xd J = VariableJacobian(*hand, 0, fk);
    ASSERT_EQ(J.cols(), hand->num_variables());
    const double h = 1e-6;
    for (int v = 0; v < q.size(); ++v) {
      Eigen::VectorXd qp = q, qm = q;
      qp[v] += h;
      qm[v] -= h;
      const Eigen::Vector3d fd = (FingertipPosition(*hand, 0, hand->JointPositions(qp)) -
                                  FingertipPosition(*hand, 0, hand->JointPositions(qm))) /
                                 (2 * h);
      EXPECT_LT((fd - J.col(v)).norm(), 1e-8) << "variable " << v;
    }
  }
}

// FK → IK round trips: 1,000 seeded random admissible configurations per built-in finger.
TEST(InverseKinematics, RoundTripsFromRandomConfigurations) {
  const HandModelPtr hand = MakeBh3Hand();
  std::mt19937_64 rng(4);
  const Eigen::Isometry3d X_WL = Eigen::Isometry3d::Identity();
  for (int f = 0; f < 3; ++f) {
    int within = 0;
    for (int s = 0; s < 1000; ++s) {
      const Eigen::VectorXd q = testing::RandomVariables(*hand, rng);
      const Eigen::Vector3d target = FingertipPosition(*hand, f, hand->JointPositions(q));
      const IkResult ik = SolveFingerIk(*hand, X_WL, {{f, target}}, hand->MidRangeVariables());
      ASSERT_TRUE(ik.reached) << "finger " << f << " sample " << s << " residual " << ik.residual[0];
      EXPECT_LT((FingertipPosition(*hand, f, hand->JointPositions(ik.q)) - target).norm(), 1e-9);
      EXPECT_LT((ik.p_WT[0] - target).norm(), 1e-9);
      within += ik.within_limits ? 1 : 0;
    }
    // The targets were made within limits, so a solution within limits exists for each.
    EXPECT_EQ(within, 1000) << "finger " << f;
  }
}

TEST(InverseKinematics, ReportsUnreachableWithResidual) {
  const HandModelPtr hand = MakeBh3Hand();
  // 0.5 m straight above the thumb root, far beyond its 101 mm reach.
  const Eigen::Vector3d target(0, 0.5, 0.03);
  const IkResult ik =
      SolveFingerIk(*hand, Eigen::Isometry3d::Identity(), {{0, target}}, hand->MidRangeVariables());
  EXPECT_FALSE(ik.reached);
  EXPECT_NEAR(ik.residual[0], 0.5 - 0.101, 1e-6);  // the closest point is the straight finger's tip
  EXPECT_NEAR(ik.p_WT[0].y(), 0.101, 1e-6);
}

TEST(InverseKinematics, ReachesOutsideLimitsWhenItMust) {
  const HandModelPtr hand = MakeBh3Hand();
  // Thumb flexed 120° at the root (limit 80°) with a straight distal: no posture within limits
  // reaches this point, one outside does.
  Eigen::VectorXd theta = Eigen::VectorXd::Zero(hand->num_joints());
  theta[hand->FindJoint("thumb_flex1")] = 120 * kDeg;
  const Eigen::Vector3d target = FingertipPosition(*hand, 0, theta);
  const IkResult ik =
      SolveFingerIk(*hand, Eigen::Isometry3d::Identity(), {{0, target}}, hand->MidRangeVariables());
  EXPECT_TRUE(ik.reached);
  EXPECT_FALSE(ik.within_limits);
}

TEST(InverseKinematics, RejectsBadInput) {
  const HandModelPtr hand = MakeBh3Hand();
  EXPECT_THROW((void)SolveFingerIk(*hand, Eigen::Isometry3d::Identity(), {{7, Eigen::Vector3d::Zero()}},
                                   hand->MidRangeVariables()),
               std::invalid_argument);
  EXPECT_THROW((void)SolveFingerIk(*hand, Eigen::Isometry3d::Identity(), {{0, Eigen::Vector3d::Zero()}},
                                   Eigen::VectorXd::Zero(2)),
               std::invalid_argument);
}

// The planner's starts reuse one FingerIkSolver for one set of contacts across palm poses and
// seeds: every answer must be the one a fresh SolveFingerIk gives, to the last bit. The palm is
// moved up to 3 cm and turned up to 0.6 rad from where the targets were made, so some starts miss
// a contact within the limits and take the unbounded phase too.
TEST(InverseKinematics, ReusedSolverGivesFreshAnswersBitForBit) {
  const HandModelPtr hand = MakeBh3Hand();
  std::mt19937_64 rng(9);
  std::normal_distribution<double> normal(0.0, 1.0);
  const Eigen::VectorXd q_made = testing::RandomVariables(*hand, rng);
  std::vector<FingerTarget> targets;
  for (int f = 0; f < 3; ++f) targets.push_back({f, FingertipPosition(*hand, f, hand->JointPositions(q_made))});
  FingerIkSolver reused(*hand, targets);
  int unreached = 0, outside = 0;
  for (int s = 0; s < 300; ++s) {
    Eigen::Isometry3d X_WL = Eigen::Isometry3d::Identity();
    X_WL.translation() = 0.01 * Eigen::Vector3d(normal(rng), normal(rng), normal(rng));
    const Eigen::Vector3d axis = Eigen::Vector3d(normal(rng), normal(rng), normal(rng)).normalized();
    X_WL.linear() = Eigen::AngleAxisd(0.2 * normal(rng), axis).toRotationMatrix();
    const Eigen::VectorXd seed = testing::RandomVariables(*hand, rng);
    const IkResult a = reused.Solve(X_WL, seed);
    const IkResult b = SolveFingerIk(*hand, X_WL, targets, seed);
    ASSERT_EQ(a.q, b.q) << "call " << s;
    ASSERT_EQ(a.residual, b.residual) << "call " << s;
    ASSERT_EQ(a.reached, b.reached) << "call " << s;
    ASSERT_EQ(a.within_limits, b.within_limits) << "call " << s;
    for (size_t k = 0; k < targets.size(); ++k) ASSERT_EQ(a.p_WT[k], b.p_WT[k]) << "call " << s;
    unreached += a.reached ? 0 : 1;
    outside += a.within_limits ? 0 : 1;
  }
  // Both phases were exercised: some palms leave a contact out of reach or out of the limits.
  EXPECT_GT(unreached + outside, 0);
  EXPECT_LT(unreached, 300);
  EXPECT_THROW(FingerIkSolver(*hand, {{7, Eigen::Vector3d::Zero()}}), std::invalid_argument);
  EXPECT_THROW((void)reused.Solve(Eigen::Isometry3d::Identity(), Eigen::VectorXd::Zero(2)), std::invalid_argument);
  Eigen::VectorXd nan_seed = hand->MidRangeVariables();
  nan_seed[0] = std::nan("");
  EXPECT_THROW((void)reused.Solve(Eigen::Isometry3d::Identity(), nan_seed), std::invalid_argument);
}

}  // namespace
}  // namespace grasp
