// human.finger_map on the wire: each robot finger's contact is the tip of the human finger its
// entry names (or the finger named like it), L_H and L_θ the means over the mapped fingers, on
// every recorded MediaPipe frame; a map naming a finger the hand lacks is refused.

#include "landmark_inputs.h"

#include <gtest/gtest.h>

#include <array>
#include <map>
#include <string>

#include "conversions.h"
#include "grasp/builtin_hands.h"
#include "grasp/landmarks.h"
#include "test_util.h"
#include "validation.h"

namespace grasp::wire {
namespace {

// MediaPipe's fingertip landmarks, thumb..pinky.
constexpr std::array<int, 5> kTip = {4, 8, 12, 16, 20};

v1::PlanGraspRequest FrameRequest(const std::vector<Eigen::Vector3d>& frame,
                                  const std::map<std::string, v1::HumanFinger>& finger_map) {
  v1::PlanGraspRequest r;
  r.mutable_hand()->set_hand_id("bh3");
  for (const Eigen::Vector3d& p : frame) *r.mutable_human()->add_landmarks() = ToProto(p);
  for (const auto& [robot, human] : finger_map) (*r.mutable_human()->mutable_finger_map())[robot] = human;
  return r;
}

// Every frame twice: the default map (bh3's thumb, index and middle by name) and one sending the
// index and middle fingers to the human ring and pinky fingers.
TEST(FingerMap, EachRobotFingerTakesTheMappedHumanFingertip) {
  const HandModelPtr bh3 = MakeBh3Hand();
  const auto frames = testing::MediaPipeFrames();
  ASSERT_EQ(frames.size(), 325u);
  const std::map<std::string, v1::HumanFinger> swapped = {
      {"thumb", v1::HUMAN_FINGER_THUMB}, {"index", v1::HUMAN_FINGER_RING}, {"middle", v1::HUMAN_FINGER_PINKY}};
  const std::map<std::string, int> by_name = {{"thumb", 0}, {"index", 1}, {"middle", 2}};
  const std::map<std::string, int> by_map = {{"thumb", 0}, {"index", 3}, {"middle", 4}};
  for (size_t i = 0; i < frames.size(); ++i) {
    const LandmarkHand human = HumanHandFromLandmarks(frames[i], Eigen::Isometry3d::Identity(), Handedness::kUnknown);
    for (const bool use_map : {false, true}) {
      v1::PlanGraspRequest r = FrameRequest(frames[i], use_map ? swapped : std::map<std::string, v1::HumanFinger>{});
      ASSERT_TRUE(ValidatePlanRequest(r, RequestLimits{}).ok()) << "frame " << i;
      ASSERT_NO_THROW(ApplyLandmarks(*bh3, r)) << "frame " << i;
      ASSERT_EQ(r.contacts_size(), 3) << "frame " << i;
      const auto& expected = use_map ? by_map : by_name;
      double straight = 0.0, reach = 0.0;
      for (const v1::Contact& c : r.contacts()) {
        ASSERT_EQ(expected.count(c.finger()), 1u) << c.finger();
        const int h = expected.at(c.finger());
        EXPECT_TRUE(FromProto(c.position()).isApprox(frames[i][kTip[static_cast<size_t>(h)]], 1e-12))
            << "frame " << i << ", " << c.finger() << (use_map ? " (mapped)" : " (by name)");
        straight += human.straight_length[static_cast<size_t>(h)];
        reach += human.reach[static_cast<size_t>(h)];
      }
      EXPECT_NEAR(r.human().finger_length(), straight / 3.0, 1e-12) << "frame " << i;
      EXPECT_NEAR(r.human().reach(), reach / 3.0, 1e-12) << "frame " << i;
    }
  }
}

TEST(FingerMap, AnEntryNamingAFingerTheHandLacksIsRefused) {
  const HandModelPtr bh3 = MakeBh3Hand();
  v1::PlanGraspRequest r =
      FrameRequest(testing::MediaPipeFrames().front(), {{"thumb", v1::HUMAN_FINGER_THUMB}, {"pinky", v1::HUMAN_FINGER_PINKY}});
  ASSERT_TRUE(ValidatePlanRequest(r, RequestLimits{}).ok());
  try {
    ApplyLandmarks(*bh3, r);
    FAIL() << "accepted";
  } catch (const FieldError& e) {
    EXPECT_EQ(e.field(), "human.finger_map");
    const grpc::Status s = ToStatus(e);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_EQ(s.error_message(), "human.finger_map: hand 'bh3' has no finger 'pinky'");
  }
  EXPECT_EQ(r.contacts_size(), 0);
}

}  // namespace
}  // namespace grasp::wire
