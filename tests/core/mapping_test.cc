#include <gtest/gtest.h>

#include "grasp/builtin_hands.h"
#include "grasp/human_mapping.h"

namespace grasp {
namespace {

// A worked example of eqs. (1)–(6), by hand:
//   contacts (0,0,0), (0.02,0,0), (0.01,0.03,0)  ⇒  C = (0.01, 0.01, 0)
//   L_R = 0.101 (bh3), L_H = 0.08, L_θ = 0.06  ⇒  k_L = 1.2625, k_θ = 0.75, k = 0.946875
//   r_H = (0.01, 0.01, −0.05)  ⇒  r_R⁰ = k (r_H − C) + C = (0.01, 0.01, −0.04734375)
TEST(Mapping, WorkedExample) {
  const HandModelPtr hand = MakeBh3Hand();
  HumanHand human;
  human.X_WH.translation() = Eigen::Vector3d(0.01, 0.01, -0.05);
  human.X_WH.linear() = Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  human.finger_length = 0.08;
  human.reach = 0.06;
  const MappingResult m = MapHumanToRobot(
      *hand, {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(0.02, 0, 0), Eigen::Vector3d(0.01, 0.03, 0)}, human,
      0.0);
  EXPECT_TRUE(m.p_WC.isApprox(Eigen::Vector3d(0.01, 0.01, 0), 1e-15));
  EXPECT_NEAR(m.k_L, 1.2625, 1e-15);
  EXPECT_NEAR(m.k_theta, 0.75, 1e-15);
  EXPECT_NEAR(m.scale, 0.946875, 1e-15);
  EXPECT_TRUE(m.X_WF.translation().isApprox(Eigen::Vector3d(0.01, 0.01, -0.04734375), 1e-14));
  EXPECT_TRUE(m.X_WF.linear().isApprox(human.X_WH.linear(), 1e-15));  // orientation copied
  EXPECT_TRUE(m.X_WL.isApprox(m.X_WF, 1e-15));                        // bh3: palm link = palm frame
}

TEST(Mapping, GivenScaleAndPalmFrameOffset) {
  // A hand whose paper palm frame sits 2 cm along +z of its palm link, turned 90° about x.
  HandModelSpec s;
  s.id = "offset";
  s.palm_link = "base";
  Joint j;
  j.name = "j";
  j.lower = -1;
  j.upper = 1;
  s.joints = {j};
  Finger f;
  f.name = "f";
  f.chain = {0};
  f.p_ET = Eigen::Vector3d(0, 0.05, 0);
  s.fingers = {f};
  s.X_LF.translation() = Eigen::Vector3d(0, 0, 0.02);
  s.X_LF.linear() = Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitX()).toRotationMatrix();
  const HandModelPtr hand = HandModel::Create(s);
  HumanHand human;
  human.X_WH.translation() = Eigen::Vector3d(0.1, 0, 0);
  const MappingResult m = MapHumanToRobot(*hand, {Eigen::Vector3d(0, 0, 0)}, human, 2.0);
  EXPECT_DOUBLE_EQ(m.scale, 2.0);
  EXPECT_DOUBLE_EQ(m.k_L, 0.0);
  EXPECT_TRUE(m.X_WF.translation().isApprox(Eigen::Vector3d(0.2, 0, 0), 1e-15));
  // The palm frame lands where eq. (6) puts it: X_WL · X_LF = X_WF.
  EXPECT_TRUE((m.X_WL * hand->X_LF()).isApprox(m.X_WF, 1e-14));
  EXPECT_TRUE(m.X_WF.linear().isApprox(Eigen::Matrix3d::Identity(), 1e-15));
}

TEST(Mapping, RejectsMissingLengthsAndBadScale) {
  const HandModelPtr hand = MakeBh3Hand();
  HumanHand human;
  try {
    (void)MapHumanToRobot(*hand, {Eigen::Vector3d::Zero()}, human, 0.0);
    FAIL() << "expected std::invalid_argument";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("human.finger_length"), std::string::npos) << e.what();
  }
  EXPECT_THROW((void)MapHumanToRobot(*hand, {Eigen::Vector3d::Zero()}, human, -1.0), std::invalid_argument);
  EXPECT_THROW((void)MapHumanToRobot(*hand, {}, human, 1.0), std::invalid_argument);
  EXPECT_THROW((void)MapHumanToRobot(*hand, {Eigen::Vector3d(NAN, 0, 0)}, human, 1.0), std::invalid_argument);
}

}  // namespace
}  // namespace grasp
