#include "grasp/dexterity.h"

#include <gtest/gtest.h>

#include "grasp/builtin_hands.h"

namespace grasp {
namespace {

constexpr double kDeg = M_PI / 180.0;

TEST(Dexterity, JointDexterityEdgeCases) {
  EXPECT_DOUBLE_EQ(JointDexterity(0.5, 0.0, 1.0), 1.0);   // mid-range
  EXPECT_DOUBLE_EQ(JointDexterity(0.0, 0.0, 1.0), 0.0);   // at a limit
  EXPECT_DOUBLE_EQ(JointDexterity(1.0, 0.0, 1.0), 0.0);   // at the other
  EXPECT_DOUBLE_EQ(JointDexterity(0.75, 0.0, 1.0), 0.5);  // half way
  EXPECT_DOUBLE_EQ(JointDexterity(1.5, 0.0, 1.0), -1.0);  // outside: negative, formula as written
  EXPECT_DOUBLE_EQ(JointDexterity(-0.25, 0.0, 1.0), -0.5);
  // The paper's flexion range ±80°: 40° is half way.
  EXPECT_NEAR(JointDexterity(40 * kDeg, -80 * kDeg, 80 * kDeg), 0.5, 1e-15);
}

TEST(Dexterity, HandDexterityIsTheMinimumAndNamesTheJoint) {
  const HandModelPtr hand = MakeBh3Hand();
  Eigen::VectorXd theta = Eigen::VectorXd::Zero(hand->num_joints());
  const DexterityReport mid = EvaluateDexterity(*hand, theta);
  EXPECT_DOUBLE_EQ(mid.dexterity, 1.0);
  EXPECT_TRUE(mid.within_limits);
  theta[hand->FindJoint("index_flex2")] = 60 * kDeg;     // dxt 0.25
  theta[hand->FindJoint("middle_lateral")] = 10 * kDeg;  // dxt 0.5
  const DexterityReport r = EvaluateDexterity(*hand, theta);
  EXPECT_NEAR(r.dexterity, 0.25, 1e-12);
  EXPECT_EQ(hand->joints()[r.limiting_joint].name, "index_flex2");
  EXPECT_TRUE(r.within_limits);
  theta[hand->FindJoint("thumb_lateral")] = 30 * kDeg;  // outside ±20°: dxt −0.5
  const DexterityReport out = EvaluateDexterity(*hand, theta);
  EXPECT_NEAR(out.dexterity, -0.5, 1e-12);
  EXPECT_EQ(hand->joints()[out.limiting_joint].name, "thumb_lateral");
  EXPECT_FALSE(out.within_limits);
  int limiting = -1;
  EXPECT_DOUBLE_EQ(HandDexterity(*hand, theta, &limiting), out.dexterity);
  EXPECT_EQ(limiting, out.limiting_joint);
}

TEST(Dexterity, CoupledJointsCountWithTheirOwnLimits) {
  HandModelSpec s;
  s.id = "coupled";
  s.palm_link = "palm";
  Joint a;
  a.name = "a";
  a.lower = -1.0;
  a.upper = 1.0;
  Joint b = a;
  b.name = "b";
  b.parent = 0;
  b.X_AJ.translation() = Eigen::Vector3d(0, 0.05, 0);
  b.lower = 0.0;  // narrower range, mid 0.25
  b.upper = 0.5;
  s.joints = {a, b};
  Finger f;
  f.name = "f";
  f.chain = {1};
  f.p_ET = Eigen::Vector3d(0, 0.03, 0);
  s.fingers = {f};
  s.couplings.push_back({"b", "a", 0.5, 0.25});  // θ_b = 0.5 θ_a + 0.25
  const HandModelPtr hand = HandModel::Create(s);
  ASSERT_EQ(hand->num_variables(), 1);
  // q = 0.4: θ_a = 0.4 (dxt 0.6), θ_b = 0.45 (dxt 1 − 0.2/0.25 = 0.2): b limits the hand.
  const Eigen::VectorXd theta = hand->JointPositions(Eigen::VectorXd::Constant(1, 0.4));
  EXPECT_NEAR(theta[1], 0.45, 1e-15);
  const DexterityReport r = EvaluateDexterity(*hand, theta);
  EXPECT_NEAR(r.joint_dexterity[0], 0.6, 1e-12);
  EXPECT_NEAR(r.dexterity, 0.2, 1e-12);
  EXPECT_EQ(r.limiting_joint, 1);
  // One variable moves this finger: its Jacobian is 3 × 1, so the measures use one singular value.
  EXPECT_GT(r.fingers[0].manipulability, 0.0);
  EXPECT_DOUBLE_EQ(r.fingers[0].inverse_condition_number, 1.0);
}

TEST(Dexterity, ClassicalMeasuresOnHandComputedJacobians) {
  const HandModelPtr hand = MakeBh3Hand();
  Eigen::VectorXd theta = Eigen::VectorXd::Zero(hand->num_joints());
  // Straight finger: the two flexion columns are parallel, a singularity.
  const DexterityReport straight = EvaluateDexterity(*hand, theta);
  EXPECT_NEAR(straight.fingers[0].manipulability, 0.0, 1e-12);
  EXPECT_NEAR(straight.fingers[0].inverse_condition_number, 0.0, 1e-9);
  // Thumb with the distal joint at 90°: J = [[−l1,0,0],[0,−l2,−l2],[0,−l1,0]] (worked by hand),
  // |det J| = l1²·l2, singular values of J by hand: {l1, ...}; compare det and ratio.
  theta[hand->FindJoint("thumb_flex2")] = 90 * kDeg;
  const DexterityReport bent = EvaluateDexterity(*hand, theta);
  const double l1 = 0.056, l2 = 0.045;
  EXPECT_NEAR(bent.fingers[0].manipulability, l1 * l1 * l2, 1e-15);
  Eigen::Matrix3d J;
  J << -l1, 0, 0, 0, -l2, -l2, 0, -l1, 0;
  const Eigen::Vector3d sv = Eigen::JacobiSVD<Eigen::Matrix3d>(J).singularValues();
  EXPECT_NEAR(bent.fingers[0].inverse_condition_number, sv[2] / sv[0], 1e-12);
}

TEST(Dexterity, RejectsBadInput) {
  const HandModelPtr hand = MakeBh3Hand();
  EXPECT_THROW((void)EvaluateDexterity(*hand, Eigen::VectorXd::Zero(3)), std::invalid_argument);
  Eigen::VectorXd theta = Eigen::VectorXd::Zero(hand->num_joints());
  theta[4] = std::nan("");
  try {
    (void)EvaluateDexterity(*hand, theta);
    FAIL() << "expected std::invalid_argument";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("index_flex1"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace grasp
