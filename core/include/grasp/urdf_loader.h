#pragma once

// Loading a hand from URDF text plus a manifest (the core side of API.md's HandDescription).
//
// Only kinematics are read: links, joints (origin, axis, limits, <mimic>). Visuals, collisions and
// meshes are ignored, and no file or package:// path inside the URDF is ever opened.

#include <Eigen/Geometry>
#include <string>
#include <vector>

#include "grasp/hand_model.h"

namespace grasp {

/// A fingertip: the point `tip_offset` (m) in the frame of link `tip_link`.
struct FingerDescription {
  std::string name;
  std::string tip_link;
  Eigen::Vector3d tip_offset = Eigen::Vector3d::Zero();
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
/// Throws std::invalid_argument saying what was expected and what came: malformed XML (with the
/// parser's own message), unknown palm or tip link, a tip link not below the palm link, a
/// continuous, floating or planar joint in a chain, missing limits, non-finite numbers, bad couplings.
[[nodiscard]] HandModelPtr LoadHand(const HandDescription& description);

}  // namespace grasp
