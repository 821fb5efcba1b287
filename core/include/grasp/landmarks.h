#pragma once

// The human hand from tracked landmarks: MediaPipe Hands' 21 landmarks (order and names as in
// MediaPipe's documentation: 0 wrist; 1–4 thumb CMC, MCP, IP, tip; 5–8 index MCP, PIP, DIP, tip;
// 9–12 middle; 13–16 ring; 17–20 pinky) → the paper's inputs: fingertip contacts, the human palm
// frame, L_H and L_θ.
//
// The human palm frame H (the same convention as a robot hand's palm frame F, HandModel::X_LF):
//   origin  the centre of the finger roots: the mean of the index, middle, ring and pinky MCPs
//           (5, 9, 13, 17; MediaPipe's own world-landmark origin is near it);
//   y       along the fingers: from the wrist (0) towards the middle MCP (9);
//   z       the palm normal, out of the palm on the palmar side (where a grasped object is);
//   x       y × z, across the knuckles: towards the index on a right hand, the pinky on a left.
// Handedness: on a right hand, (index MCP − pinky MCP) × y points palmar, on a left hand dorsal.
// Which side is palmar is read from the fingertips (fingers flex to the palmar side): when their
// mean is more than kChiralityThreshold off the palm plane, the landmarks tell their handedness.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <optional>
#include <string>
#include <vector>

namespace grasp {

enum class Handedness { kUnknown, kRight, kLeft };
enum class HumanFinger { kThumb, kIndex, kMiddle, kRing, kPinky };

inline constexpr int kNumLandmarks = 21;
/// Fingertip offset from the palm plane (m) above which the landmarks decide their handedness.
inline constexpr double kChiralityThreshold = 0.01;

[[nodiscard]] std::string_view ToString(HumanFinger finger);
/// "thumb", "index", "middle", "ring", "pinky" (also "little" for the pinky); nullopt otherwise.
[[nodiscard]] std::optional<HumanFinger> HumanFingerFromName(std::string_view name);

struct LandmarkHand {
  Eigen::Isometry3d X_WH = Eigen::Isometry3d::Identity();  ///< human palm frame in world
  std::array<Eigen::Vector3d, 5> tip_W;                    ///< fingertips in world (thumb..pinky)
  std::array<Eigen::Vector3d, 5> root_W;                   ///< finger roots: thumb CMC, the MCPs
  std::array<double, 5> straight_length{};                 ///< sum of the finger's three bones (m)
  std::array<double, 5> reach{};                           ///< |tip − root| now (m)
  Handedness handedness = Handedness::kUnknown;            ///< what was used (declared or read)
  Handedness observed = Handedness::kUnknown;              ///< what the landmarks tell
};

/// Landmarks p_M (21, in the tracker's frame M, metres), X_WM the tracker frame in world. With
/// `declared` kUnknown the landmarks' own handedness is used (right when they do not tell).
/// Throws std::invalid_argument naming "human.landmarks" for a wrong count, non-finite or
/// degenerate landmarks (coincident wrist and knuckles), and "human.handedness" when the declared
/// handedness contradicts what the landmarks tell.
[[nodiscard]] LandmarkHand HumanHandFromLandmarks(const std::vector<Eigen::Vector3d>& p_M,
                                                  const Eigen::Isometry3d& X_WM, Handedness declared);

}  // namespace grasp
