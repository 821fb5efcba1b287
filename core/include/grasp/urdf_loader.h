#pragma once

// Loading a hand from URDF text plus a manifest (the core side of the proto's HandDescription).
//
// Read: links, joints (origin, axis, limits, <mimic>) and each hand link's <collision> boxes,
// cylinders and spheres (HandModel::bodies). Visuals are ignored; a <collision> mesh is never opened:
// it is a warning (HandModel::warnings) and the link's capsule stands in for it.
//
// URDF text may come from untrusted clients, so LoadHand is safe for any byte string: it returns a
// valid model or throws std::invalid_argument, in time and memory bounded by the caps below.
// - No file or network access: the text is parsed from memory (urdfdom 3.0.1, which on Debian 12
//   uses TinyXML 2.6.2), and nothing named inside it is ever opened: mesh and texture filenames,
//   package:// URIs, <xacro:include>, a DOCTYPE's SYSTEM id (checked with strace).
// - Before the parser sees it, the text is checked without recursion: at most kMaxUrdfBytes,
//   valid UTF-8 without NUL bytes, no DOCTYPE or ENTITY declaration (nor any other <!...> besides
//   comments and CDATA), well-formed, elements nested at most kMaxUrdfDepth deep with at most
//   kMaxUrdfAttributes attributes each, at most kMaxUrdfLinks links and kMaxUrdfJoints joints, no
//   '%' outside comments (urdfdom 3.0.1 hands some attribute values to printf as the format).
// - The joints must make a tree: every joint names an existing parent and child link, no link is
//   the child of two joints, no link is its own ancestor.
// - Every number the loader uses is finite: origin xyz and rpy, axis (also non-zero), limit lower
//   and upper (lower < upper), mimic multiplier and offset. Effort and velocity are not used.

#include <Eigen/Geometry>
#include <cstddef>
#include <optional>
#include <string>
#include <vector>

#include "grasp/hand_model.h"

namespace grasp {

/// Caps on a URDF (hostile input). The largest real hand (Shadow: 31 kB, 33 links, 32 joints, 5
/// levels of elements) is far below each. The server caps a whole request separately.
/// Bytes of URDF text: 1 MiB, over 30 times the Shadow hand.
inline constexpr std::size_t kMaxUrdfBytes = std::size_t{1} << 20;
/// Element nesting depth (<robot> is level 1; URDF needs about 5). The parser recurses per level.
inline constexpr int kMaxUrdfDepth = 32;
/// Attributes on one element (URDF needs at most 4); the parser finds each by a linear search.
inline constexpr int kMaxUrdfAttributes = 32;
/// <link> and <joint> elements of the robot: room for a hand on an arm on a body.
inline constexpr int kMaxUrdfLinks = 256;
inline constexpr int kMaxUrdfJoints = 256;

/// A fingertip: the point `tip_offset` (m) in the frame of link `tip_link`.
struct FingerDescription {
  std::string name;
  std::string tip_link;
  Eigen::Vector3d tip_offset = Eigen::Vector3d::Zero();
  /// m (Finger::link_radius). Given: the finger's link capsules of this radius are its collision
  /// bodies, whatever its URDF says; unset: its links' URDF <collision> primitives, capsules of
  /// kDefaultLinkRadius where they have none.
  std::optional<double> link_radius = std::nullopt;
};

/// Limits that replace a joint's URDF <limit> (for files whose limits are known to be wrong).
struct JointLimitOverride {
  std::string joint;
  double lower = 0.0;
  double upper = 0.0;
};

/// Everything needed to build a HandModel from a URDF.
struct HandDescription {
  std::string id;         ///< hand name
  std::string urdf;       ///< URDF XML text
  std::string palm_link;  ///< the link every finger hangs from; palm poses are of this link
  std::vector<FingerDescription> fingers;
  /// Couplings the URDF does not state; an entry for a joint replaces that joint's <mimic>.
  std::vector<JointCoupling> couplings;
  /// Limits that replace the URDF's, per joint.
  std::vector<JointLimitOverride> joint_limits;
  /// X_LF: the paper's palm frame in the palm link frame.
  Eigen::Isometry3d palm_frame = Eigen::Isometry3d::Identity();
};

/// Builds the model. Every finger's chain runs from `palm_link` down to its tip link; fixed
/// joints are folded into the transforms; revolute and prismatic joints become hand joints.
/// Throws std::invalid_argument saying what was expected and what came: text over a cap above,
/// malformed XML (with the parser's own message), a DOCTYPE or ENTITY declaration, joints that do
/// not make a tree, unknown palm or tip link, a tip link not below the palm link, a continuous,
/// floating or planar joint in a chain, missing limits, non-finite numbers, a zero axis, lower
/// above upper, bad couplings. No other exception escapes.
[[nodiscard]] HandModelPtr LoadHand(const HandDescription& description);

}  // namespace grasp
