#include "grasp/landmarks.h"

#include <cmath>

#include "check.h"

namespace grasp {
namespace {

// Landmark indices of each finger: root, then the three joints/tip along it.
constexpr std::array<std::array<int, 4>, 5> kChains{{
    {1, 2, 3, 4},      // thumb: CMC, MCP, IP, tip
    {5, 6, 7, 8},      // index: MCP, PIP, DIP, tip
    {9, 10, 11, 12},   // middle
    {13, 14, 15, 16},  // ring
    {17, 18, 19, 20},  // pinky
}};

}  // namespace

std::string_view ToString(HumanFinger finger) {
  switch (finger) {
    case HumanFinger::kThumb:
      return "thumb";
    case HumanFinger::kIndex:
      return "index";
    case HumanFinger::kMiddle:
      return "middle";
    case HumanFinger::kRing:
      return "ring";
    case HumanFinger::kPinky:
      return "pinky";
  }
  return "";
}

std::optional<HumanFinger> HumanFingerFromName(std::string_view name) {
  if (name == "thumb") return HumanFinger::kThumb;
  if (name == "index") return HumanFinger::kIndex;
  if (name == "middle") return HumanFinger::kMiddle;
  if (name == "ring") return HumanFinger::kRing;
  if (name == "pinky" || name == "little") return HumanFinger::kPinky;
  return std::nullopt;
}

LandmarkHand HumanHandFromLandmarks(const std::vector<Eigen::Vector3d>& p_M, const Eigen::Isometry3d& X_WM,
                                    Handedness declared) {
  GRASP_CHECK_ARG(p_M.size() == static_cast<size_t>(kNumLandmarks),
                  "human.landmarks: expected the " << kNumLandmarks << " MediaPipe hand landmarks, got "
                                                   << p_M.size());
  for (size_t i = 0; i < p_M.size(); ++i)
    GRASP_CHECK_ARG(p_M[i].allFinite(), "human.landmarks[" << i << "]: not finite");
  GRASP_CHECK_ARG(X_WM.matrix().allFinite() && IsRotation(X_WM.linear()),
                  "human.landmarks_pose: not a finite rigid pose");
  std::vector<Eigen::Vector3d> p(p_M.size());
  for (size_t i = 0; i < p.size(); ++i) p[i] = X_WM * p_M[i];

  LandmarkHand out;
  const Eigen::Vector3d origin = (p[5] + p[9] + p[13] + p[17]) / 4.0;
  const Eigen::Vector3d along = p[9] - p[0];
  GRASP_CHECK_ARG(along.norm() > 1e-4, "human.landmarks: wrist (0) and middle MCP (9) coincide");
  const Eigen::Vector3d y = along.normalized();
  Eigen::Vector3d across = p[5] - p[17];  // pinky MCP → index MCP
  across -= across.dot(y) * y;
  GRASP_CHECK_ARG(across.norm() > 1e-4,
                  "human.landmarks: index (5) and pinky (17) MCPs do not span the palm with the wrist");
  across.normalize();
  // Right hand: across × y is palmar. The fingertips, flexed to the palmar side, tell which it is.
  const Eigen::Vector3d normal = across.cross(y);
  const double tip_side = ((p[8] + p[12] + p[16] + p[20]) / 4.0 - origin).dot(normal);
  if (tip_side > kChiralityThreshold) out.observed = Handedness::kRight;
  if (tip_side < -kChiralityThreshold) out.observed = Handedness::kLeft;
  if (declared != Handedness::kUnknown && out.observed != Handedness::kUnknown) {
    GRASP_CHECK_ARG(declared == out.observed,
                    "human.handedness: declared " << (declared == Handedness::kRight ? "right" : "left")
                                                  << " but the landmarks are a "
                                                  << (out.observed == Handedness::kRight ? "right" : "left")
                                                  << " hand (fingertips " << std::abs(tip_side) * 1e3
                                                  << " mm on that side of the palm)");
  }
  out.handedness = declared != Handedness::kUnknown        ? declared
                   : out.observed != Handedness::kUnknown ? out.observed
                                                          : Handedness::kRight;
  const Eigen::Vector3d x = out.handedness == Handedness::kRight ? across : Eigen::Vector3d(-across);
  const Eigen::Vector3d z = x.cross(y);  // palmar on either hand
  out.X_WH.linear().col(0) = x;
  out.X_WH.linear().col(1) = y;
  out.X_WH.linear().col(2) = z;
  out.X_WH.translation() = origin;

  for (size_t f = 0; f < kChains.size(); ++f) {
    const auto& c = kChains[f];
    out.root_W[f] = p[c[0]];
    out.tip_W[f] = p[c[3]];
    out.straight_length[f] = (p[c[1]] - p[c[0]]).norm() + (p[c[2]] - p[c[1]]).norm() + (p[c[3]] - p[c[2]]).norm();
    out.reach[f] = (p[c[3]] - p[c[0]]).norm();
  }
  return out;
}

}  // namespace grasp
