// Landmarks → the paper's inputs, on real recorded MediaPipe frames (../shared/data/mediapipe).

#include "grasp/landmarks.h"

#include <gtest/gtest.h>

#include <stdexcept>

#include "test_util.h"

namespace grasp {
namespace {

TEST(Landmarks, PalmFrameOnEveryRecordedFrame) {
  const auto frames = testing::MediaPipeFrames();
  ASSERT_EQ(frames.size(), 325u);
  Eigen::Isometry3d X_WM = Eigen::Isometry3d::Identity();
  X_WM.linear() = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  X_WM.translation() = Eigen::Vector3d(0.3, -0.2, 0.5);
  for (size_t i = 0; i < frames.size(); ++i) {
    const LandmarkHand h = HumanHandFromLandmarks(frames[i], X_WM, Handedness::kUnknown);
    const Eigen::Matrix3d R = h.X_WH.linear();
    EXPECT_TRUE((R.transpose() * R).isIdentity(1e-12)) << "frame " << i;
    EXPECT_NEAR(R.determinant(), 1.0, 1e-12);
    // Origin at the mean of the four MCPs; y from the wrist towards the middle MCP.
    const Eigen::Vector3d mcps = X_WM * ((frames[i][5] + frames[i][9] + frames[i][13] + frames[i][17]) / 4.0);
    EXPECT_TRUE(h.X_WH.translation().isApprox(mcps, 1e-12));
    EXPECT_GT(R.col(1).dot(X_WM.linear() * (frames[i][9] - frames[i][0])), 0.0);
    // One signer's right hand throughout (the fingertips lie on the palmar side, +z).
    EXPECT_EQ(h.observed, Handedness::kRight) << "frame " << i;
    const Eigen::Vector3d tips = (h.tip_W[1] + h.tip_W[2] + h.tip_W[3] + h.tip_W[4]) / 4.0;
    EXPECT_GT((tips - h.X_WH.translation()).dot(R.col(2)), kChiralityThreshold);
    EXPECT_TRUE(h.tip_W[1].isApprox(X_WM * frames[i][8], 1e-12));
    for (int f = 0; f < 5; ++f) {
      EXPECT_GT(h.straight_length[f], 0.02);  // three bones of a real finger
      EXPECT_LE(h.reach[f], h.straight_length[f] + 1e-12);  // the chord is never longer than the bones
    }
  }
}

TEST(Landmarks, MirroredLandmarksAreALeftHandWithAPalmarZ) {
  const auto frames = testing::MediaPipeFrames();
  std::vector<Eigen::Vector3d> mirrored = frames[100];
  for (Eigen::Vector3d& p : mirrored) p.x() = -p.x();
  const LandmarkHand left = HumanHandFromLandmarks(mirrored, Eigen::Isometry3d::Identity(), Handedness::kUnknown);
  EXPECT_EQ(left.observed, Handedness::kLeft);
  EXPECT_EQ(left.handedness, Handedness::kLeft);
  const Eigen::Matrix3d R = left.X_WH.linear();
  EXPECT_NEAR(R.determinant(), 1.0, 1e-12);
  const Eigen::Vector3d tips = (left.tip_W[1] + left.tip_W[2] + left.tip_W[3] + left.tip_W[4]) / 4.0;
  EXPECT_GT((tips - left.X_WH.translation()).dot(R.col(2)), kChiralityThreshold);  // still palmar
  // x points to the pinky on a left hand.
  EXPECT_GT(R.col(0).dot(mirrored[17] - mirrored[5]), 0.0);
}

TEST(Landmarks, RejectsContradictionsAndBadInput) {
  const auto frames = testing::MediaPipeFrames();
  try {
    (void)HumanHandFromLandmarks(frames[0], Eigen::Isometry3d::Identity(), Handedness::kLeft);
    FAIL() << "a right hand declared left was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("human.handedness: declared left but the landmarks are a right hand"),
              std::string::npos)
        << e.what();
  }
  std::vector<Eigen::Vector3d> short_list(frames[0].begin(), frames[0].begin() + 20);
  EXPECT_THROW((void)HumanHandFromLandmarks(short_list, Eigen::Isometry3d::Identity(), Handedness::kUnknown),
               std::invalid_argument);
  std::vector<Eigen::Vector3d> nan = frames[0];
  nan[7].y() = std::nan("");
  try {
    (void)HumanHandFromLandmarks(nan, Eigen::Isometry3d::Identity(), Handedness::kUnknown);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("human.landmarks[7]: not finite"), std::string::npos) << e.what();
  }
  std::vector<Eigen::Vector3d> flat(kNumLandmarks, Eigen::Vector3d::Zero());
  EXPECT_THROW((void)HumanHandFromLandmarks(flat, Eigen::Isometry3d::Identity(), Handedness::kUnknown),
               std::invalid_argument);
}

TEST(Landmarks, FingerNames) {
  EXPECT_EQ(HumanFingerFromName("little"), HumanFinger::kPinky);
  EXPECT_EQ(HumanFingerFromName("index"), HumanFinger::kIndex);
  EXPECT_FALSE(HumanFingerFromName("finger1").has_value());
  EXPECT_EQ(ToString(HumanFinger::kThumb), "thumb");
}

}  // namespace
}  // namespace grasp
