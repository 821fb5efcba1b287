#include "grasp/urdf_loader.h"

#include <gtest/gtest.h>

#include "grasp/kinematics.h"
#include "test_util.h"

namespace grasp {
namespace {

// Two fingers hanging from `palm` below a `base` link: finger a (revolute z, fixed spacer,
// revolute y, fixed tip frame) and finger b (prismatic x, revolute mimicking a's first joint).
// Visuals point at files that do not exist; the loader must never open them.
constexpr const char* kSmallUrdf = R"(<?xml version="1.0"?>
<robot name="small">
  <link name="base"/>
  <link name="palm">
    <visual><geometry><mesh filename="package://nowhere/meshes/palm.stl"/></geometry></visual>
    <collision><geometry><mesh filename="file:///nonexistent/palm.stl"/></geometry></collision>
  </link>
  <link name="a1"/><link name="a_spacer"/><link name="a2"/><link name="a_tip"/>
  <link name="b1"/><link name="b2"/>
  <joint name="base_palm" type="fixed"><parent link="base"/><child link="palm"/>
    <origin xyz="0 0 0.1"/></joint>
  <joint name="a_j1" type="revolute"><parent link="palm"/><child link="a1"/>
    <origin xyz="0.02 0 0"/><axis xyz="0 0 1"/><limit lower="-0.5" upper="0.5" effort="1" velocity="1"/></joint>
  <joint name="a_fixed" type="fixed"><parent link="a1"/><child link="a_spacer"/>
    <origin xyz="0.05 0 0"/></joint>
  <joint name="a_j2" type="revolute"><parent link="a_spacer"/><child link="a2"/>
    <origin xyz="0 0 0" rpy="0 0 1.5707963267948966"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="1.5" effort="1" velocity="1"/></joint>
  <joint name="a_tip_joint" type="fixed"><parent link="a2"/><child link="a_tip"/>
    <origin xyz="0.03 0 0"/></joint>
  <joint name="b_slide" type="prismatic"><parent link="palm"/><child link="b1"/>
    <origin xyz="-0.02 0 0"/><axis xyz="1 0 0"/><limit lower="0" upper="0.04" effort="1" velocity="1"/></joint>
  <joint name="b_turn" type="revolute"><parent link="b1"/><child link="b2"/>
    <origin xyz="0 0 0.01"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/>
    <mimic joint="a_j1" multiplier="-2" offset="0.1"/></joint>
</robot>)";

HandDescription SmallHand() {
  HandDescription d;
  d.id = "small";
  d.urdf = kSmallUrdf;
  d.palm_link = "palm";
  d.fingers = {{"a", "a_tip", Eigen::Vector3d(0, 0, 0.005)}, {"b", "b2", Eigen::Vector3d(0.01, 0, 0)}};
  return d;
}

void ExpectRejected(const HandDescription& d, const std::string& fragment) {
  try {
    (void)LoadHand(d);
    FAIL() << "expected std::invalid_argument containing '" << fragment << "'";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
  }
}

TEST(UrdfLoader, SmallUrdfChainsMimicAndFixedJoints) {
  const HandModelPtr hand = LoadHand(SmallHand());
  ASSERT_EQ(hand->num_joints(), 4);
  EXPECT_EQ(hand->num_variables(), 3);  // b_turn follows a_j1
  EXPECT_EQ(hand->palm_link(), "palm");
  const Joint& turn = hand->joints()[hand->FindJoint("b_turn")];
  EXPECT_EQ(turn.variable, hand->joints()[hand->FindJoint("a_j1")].variable);
  EXPECT_DOUBLE_EQ(turn.multiplier, -2.0);
  EXPECT_DOUBLE_EQ(turn.offset, 0.1);
  EXPECT_EQ(hand->joints()[hand->FindJoint("b_slide")].type, JointType::kPrismatic);

  // Finger a at θ = 0: palm → (0.02,0,0) → +0.05 x → turned 90° about z → tip 0.03 along the
  // turned x (= palm y) → offset 5 mm along z.
  Eigen::VectorXd theta = Eigen::VectorXd::Zero(4);
  EXPECT_TRUE(FingertipPosition(*hand, 0, theta).isApprox(Eigen::Vector3d(0.07, 0.03, 0.005), 1e-12));
  // a_j2 = π/2 about its y (= palm −x after the 90° turn): the 3 cm tip and 5 mm offset swing.
  theta[hand->FindJoint("a_j2")] = M_PI / 2;
  EXPECT_TRUE(FingertipPosition(*hand, 0, theta).isApprox(Eigen::Vector3d(0.07, 0.005, -0.03), 1e-12))
      << FingertipPosition(*hand, 0, theta).transpose();
  // Finger b: slide 0.03 along x, then turn 0.5 about z: tip 1 cm along the turned x.
  theta.setZero();
  theta[hand->FindJoint("b_slide")] = 0.03;
  theta[hand->FindJoint("b_turn")] = 0.5;
  EXPECT_TRUE(FingertipPosition(*hand, 1, theta)
                  .isApprox(Eigen::Vector3d(0.01 + 0.01 * std::cos(0.5), 0.01 * std::sin(0.5), 0.01), 1e-12));
}

TEST(UrdfLoader, ManifestCouplingReplacesMimic) {
  HandDescription d = SmallHand();
  d.couplings.push_back({"b_turn", "a_j2", 0.5, 0.0});
  const HandModelPtr hand = LoadHand(d);
  const Joint& turn = hand->joints()[hand->FindJoint("b_turn")];
  EXPECT_EQ(turn.variable, hand->joints()[hand->FindJoint("a_j2")].variable);
  EXPECT_DOUBLE_EQ(turn.multiplier, 0.5);
}

TEST(UrdfLoader, JointLimitOverridesReplaceTheUrdfLimits) {
  HandDescription d = SmallHand();
  d.joint_limits.push_back({"a_j2", -0.25, 0.75});
  const HandModelPtr hand = LoadHand(d);
  const Joint& j = hand->joints()[hand->FindJoint("a_j2")];
  EXPECT_DOUBLE_EQ(j.lower, -0.25);
  EXPECT_DOUBLE_EQ(j.upper, 0.75);
  EXPECT_DOUBLE_EQ(hand->joints()[hand->FindJoint("a_j1")].lower, -0.5);  // the others keep theirs
  d.joint_limits = {{"a_tip_joint", 0, 1}};
  ExpectRejected(d, "joint_limits[0].joint: 'a_tip_joint' is not a movable joint");
  d.joint_limits = {{"a_j1", 1, 0}};
  ExpectRejected(d, "joint_limits[0]: expected finite lower < upper");
}

// FK_TIPS.md in the shared hands folder lists fingertip positions at q = 0 and at mid-range.
struct TipCase {
  const char* link;
  Eigen::Vector3d zero, mid;
};

void CheckTips(const HandDescription& d, const std::vector<TipCase>& tips) {
  const HandModelPtr hand = LoadHand(d);
  const Eigen::VectorXd zero = Eigen::VectorXd::Zero(hand->num_joints());
  const Eigen::VectorXd mid = hand->JointPositions(hand->MidRangeVariables());
  for (size_t i = 0; i < tips.size(); ++i) {
    EXPECT_LT((FingertipPosition(*hand, static_cast<int>(i), zero) - tips[i].zero).norm(), 1.5e-4)
        << tips[i].link;
    EXPECT_LT((FingertipPosition(*hand, static_cast<int>(i), mid) - tips[i].mid).norm(), 1.5e-4)
        << tips[i].link;
  }
}

TEST(UrdfLoader, DClawMatchesPublishedFingertips) {
  HandDescription d;
  d.id = "dclaw";
  d.urdf = testing::ReadFile(testing::SharedPath("hands/dclaw_gripper/dclaw_gripper.urdf"));
  d.palm_link = "base_link";
  const std::vector<TipCase> tips = {{"link_f1_head", {0.2348, 0.0306, 0.0536}, {0.2160, 0.1045, 0.0109}},
                                     {"link_f2_head", {0.2348, 0.0292, -0.0531}, {0.2158, -0.0447, -0.0956}},
                                     {"link_f3_head", {0.2348, -0.0597, 0.0017}, {0.2170, -0.0595, 0.0872}}};
  for (const TipCase& t : tips) d.fingers.push_back({t.link, t.link, Eigen::Vector3d::Zero()});
  CheckTips(d, tips);
  EXPECT_EQ(LoadHand(d)->num_joints(), 9);
}

TEST(UrdfLoader, AllegroMatchesPublishedFingertips) {
  HandDescription d;
  d.id = "allegro";
  d.urdf = testing::ReadFile(testing::SharedPath("hands/allegro_hand/allegro_hand_right.urdf"));
  d.palm_link = "base_link";
  const std::vector<TipCase> tips = {{"link_3.0_tip", {0.0, 0.0564, 0.1454}, {0.1053, 0.0469, 0.0376}},
                                     {"link_7.0_tip", {0.0, 0.0, 0.1482}, {0.1053, 0.0, 0.0400}},
                                     {"link_11.0_tip", {0.0, -0.0564, 0.1454}, {0.1053, -0.0469, 0.0376}},
                                     {"link_15.0_tip", {-0.0132, 0.1797, -0.0871}, {0.0887, 0.0541, 0.0004}}};
  for (const TipCase& t : tips) d.fingers.push_back({t.link, t.link, Eigen::Vector3d::Zero()});
  CheckTips(d, tips);
  const HandModelPtr hand = LoadHand(d);
  EXPECT_EQ(hand->num_joints(), 16);
  EXPECT_NEAR(hand->joints()[hand->FindJoint("joint_12.0")].lower, 0.263, 1e-12);
}

TEST(UrdfLoader, RejectsMalformedUrdfs) {
  HandDescription d = SmallHand();
  d.urdf = "<robot name='x'><link name='palm'/>";  // not well-formed XML
  ExpectRejected(d, "urdf: malformed");
  d.urdf = "";
  ExpectRejected(d, "urdf: expected URDF XML text");
  d.urdf = "<notarobot/>";
  ExpectRejected(d, "urdf: malformed");
  // A continuous joint has no limits, hence no dexterity.
  d = SmallHand();
  const std::string original = d.urdf;
  d.urdf.replace(d.urdf.find("type=\"revolute\""), 15, "type=\"continuous\"");
  ExpectRejected(d, "got continuous");
  // A joint that references a link that is not there.
  d.urdf = original;
  d.urdf.replace(d.urdf.find("<child link=\"a2\"/>"), 18, "<child link=\"zz\"/>");
  ExpectRejected(d, "urdf: malformed");
  // Two roots (a link with no parent besides base).
  d.urdf = original;
  d.urdf.replace(d.urdf.find("<link name=\"a_tip\"/>"), 20, "<link name=\"a_tip\"/><link name=\"lonely\"/>");
  ExpectRejected(d, "urdf: malformed");
}

TEST(UrdfLoader, RejectsMalformedManifests) {
  HandDescription d = SmallHand();
  d.palm_link = "hand";
  ExpectRejected(d, "palm_link: no link 'hand'");
  d = SmallHand();
  d.fingers[1].tip_link = "b9";
  ExpectRejected(d, "fingers[1] ('b').tip_link: no link 'b9'");
  d = SmallHand();
  d.palm_link = "a1";  // finger b does not hang from a1
  ExpectRejected(d, "fingers[1] ('b').tip_link: link 'b2' is not below palm link 'a1'");
  d = SmallHand();
  d.fingers[0].tip_offset.y() = NAN;
  ExpectRejected(d, "fingers[0] ('a').tip_offset: not finite");
  d = SmallHand();
  d.fingers[0].tip_link = "palm";
  ExpectRejected(d, "fingers[0] ('a'): no revolute or prismatic joint");
  d = SmallHand();
  d.couplings.push_back({"a_j9", "a_j1", 1.0, 0.0});
  ExpectRejected(d, "couplings[0].joint: 'a_j9'");
  d = SmallHand();
  d.couplings.push_back({"a_j2", "base_palm", 1.0, 0.0});
  ExpectRejected(d, "couplings[0].source_joint: 'base_palm'");
  d = SmallHand();
  d.fingers[1].name = "a";
  ExpectRejected(d, "finger 'a': duplicate name");
  d = SmallHand();
  d.id.clear();
  ExpectRejected(d, "id: expected a hand id");
}

}  // namespace
}  // namespace grasp
