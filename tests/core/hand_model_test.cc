#include "grasp/hand_model.h"

#include <gtest/gtest.h>

#include "grasp/builtin_hands.h"

namespace grasp {
namespace {

HandModelSpec ThreeJointSpec() {
  HandModelSpec s;
  s.id = "t";
  s.palm_link = "palm";
  for (int i = 0; i < 3; ++i) {
    Joint j;
    j.name = "j" + std::to_string(i);
    j.parent = i - 1;
    j.X_AJ.translation() = Eigen::Vector3d(0, i == 0 ? 0.0 : 0.04, 0);
    j.lower = -1.0;
    j.upper = 1.0;
    s.joints.push_back(j);
  }
  Finger f;
  f.name = "f";
  f.chain = {2};
  f.p_ET = Eigen::Vector3d(0, 0.02, 0);
  s.fingers.push_back(f);
  return s;
}

void ExpectRejected(const HandModelSpec& spec, const std::string& fragment) {
  try {
    (void)HandModel::Create(spec);
    FAIL() << "expected std::invalid_argument containing '" << fragment << "'";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
  }
}

TEST(HandModel, Bh3Structure) {
  const HandModelPtr hand = MakeBh3Hand();
  EXPECT_EQ(hand->id(), "bh3");
  ASSERT_EQ(hand->fingers().size(), 3u);
  EXPECT_EQ(hand->fingers()[0].name, "thumb");
  EXPECT_EQ(hand->fingers()[1].name, "index");
  EXPECT_EQ(hand->fingers()[2].name, "middle");
  EXPECT_EQ(hand->num_joints(), 9);
  EXPECT_EQ(hand->num_variables(), 9);
  EXPECT_NEAR(hand->straight_finger_length(), 0.101, 1e-12);
  for (const Finger& f : hand->fingers()) EXPECT_EQ(f.chain.size(), 3u);
  const Joint& flex = hand->joints()[hand->FindJoint("index_flex1")];
  EXPECT_NEAR(flex.lower, -80 * M_PI / 180, 1e-12);
  EXPECT_NEAR(flex.upper, 80 * M_PI / 180, 1e-12);
}

TEST(HandModel, CouplingChainsResolveToTheirIndependentJoint) {
  HandModelSpec s = ThreeJointSpec();
  s.couplings.push_back({"j1", "j0", 2.0, 0.1});   // θ1 = 2 θ0 + 0.1
  s.couplings.push_back({"j2", "j1", -0.5, 0.2});  // θ2 = −0.5 θ1 + 0.2 = −θ0 + 0.15
  const HandModelPtr hand = HandModel::Create(s);
  EXPECT_EQ(hand->num_variables(), 1);
  const Eigen::VectorXd theta = hand->JointPositions(Eigen::VectorXd::Constant(1, 0.3));
  EXPECT_NEAR(theta[0], 0.3, 1e-15);
  EXPECT_NEAR(theta[1], 0.7, 1e-15);
  EXPECT_NEAR(theta[2], -0.15, 1e-15);
  Eigen::VectorXd lo, hi;
  hand->VariableBounds(lo, hi);
  // θ1 ∈ [−1, 1] ⇒ q ∈ [−0.55, 0.45]; θ2 ∈ [−1, 1] ⇒ q ∈ [−0.85, 1.15]; θ0 ∈ [−1, 1].
  EXPECT_NEAR(lo[0], -0.55, 1e-15);
  EXPECT_NEAR(hi[0], 0.45, 1e-15);
  EXPECT_EQ(hand->fingers()[0].variables, std::vector<int>{0});
}

TEST(HandModel, RestPostureIsWhereGivenAndMidRangeElsewhere) {
  HandModelSpec s = ThreeJointSpec();
  s.joints[1].lower = -0.2;  // mid-range 0.4
  s.joints[2].rest = -0.5;
  const HandModelPtr hand = HandModel::Create(s);
  const Eigen::VectorXd rest = hand->RestVariables();
  EXPECT_DOUBLE_EQ(rest[0], 0.0);
  EXPECT_DOUBLE_EQ(rest[1], 0.4);
  EXPECT_DOUBLE_EQ(rest[2], -0.5);
  EXPECT_DOUBLE_EQ(hand->MidRangeVariables()[2], 0.0);
  // Without rests the rest posture is the mid-range posture, as for every URDF hand.
  EXPECT_EQ(MakeBh3Hand()->RestVariables(), MakeBh3Hand()->MidRangeVariables());
}

TEST(HandModel, RejectsMalformedSpecs) {
  {
    HandModelSpec s = ThreeJointSpec();
    s.joints[2].rest = 1.5;
    ExpectRejected(s, "joint 'j2'");
    ExpectRejected(s, "expected a rest position within the limits, got 1.5");
    s.joints[2].rest = std::nan("");
    ExpectRejected(s, "expected a rest position within the limits");
  }
  {
    HandModelSpec s = ThreeJointSpec();
    s.joints[1].name = "j0";
    ExpectRejected(s, "duplicate");
  }
  {
    HandModelSpec s = ThreeJointSpec();
    s.joints[1].lower = 2.0;
    ExpectRejected(s, "expected lower < upper");
  }
  {
    HandModelSpec s = ThreeJointSpec();
    s.joints[2].upper = std::nan("");
    ExpectRejected(s, "finite limits");
  }
  {
    HandModelSpec s = ThreeJointSpec();
    s.joints[0].axis_J.setZero();
    ExpectRejected(s, "non-zero axis");
  }
  {
    HandModelSpec s = ThreeJointSpec();
    s.couplings.push_back({"j1", "j2", 1.0, 0.0});
    s.couplings.push_back({"j2", "j1", 1.0, 0.0});
    ExpectRejected(s, "cycle");
  }
  {
    HandModelSpec s = ThreeJointSpec();
    s.couplings.push_back({"j1", "nope", 1.0, 0.0});
    ExpectRejected(s, "source joint 'nope'");
  }
  {
    HandModelSpec s = ThreeJointSpec();
    s.couplings.push_back({"j1", "j0", 0.0, 0.0});
    ExpectRejected(s, "non-zero multiplier");
  }
  {
    HandModelSpec s = ThreeJointSpec();
    s.fingers[0].p_ET.x() = INFINITY;
    ExpectRejected(s, "tip offset");
  }
  {
    HandModelSpec s = ThreeJointSpec();
    s.fingers.push_back(s.fingers[0]);
    ExpectRejected(s, "finger 'f': duplicate");
  }
}

}  // namespace
}  // namespace grasp
