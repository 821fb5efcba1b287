#pragma once

// The pre-grasp of a grasp: the same palm pose with the fingers opened so that each fingertip stands
// a given distance back from its contact, and the palm's withdrawal direction (an arm planner's
// approach and retreat, MoveIt's pre_grasp_posture and pre_grasp_approach).

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <optional>
#include <vector>

#include "grasp/hand_model.h"
#include "grasp/object.h"

namespace grasp {

/// One contact of the grasp: the finger (index into HandModel::fingers()), the contact point and,
/// when known, the outward surface normal (world).
struct PreGraspContact {
  int finger = -1;
  Eigen::Vector3d p_WC = Eigen::Vector3d::Zero();
  std::optional<Eigen::Vector3d> n_W;
};

struct PreGrasp {
  Eigen::VectorXd q;                  ///< hand variables of the opened posture
  Eigen::VectorXd theta;              ///< its joints (size num_joints)
  std::vector<Eigen::Vector3d> p_WT;  ///< per contact: the fingertip at the opened posture (world)
  /// Every fingertip exactly `distance` from its contact (within the IK tolerance), every joint
  /// within its limits and, with an object, every link at least the clearance from it.
  bool reached = false;
  /// Unit, world: the direction the palm withdraws along (and approaches against).
  Eigen::Vector3d approach_direction = Eigen::Vector3d::Zero();
  /// The opened hand moved along approach_direction by `distance` keeps every link the clearance
  /// from the object (sampled at quarters of the distance); true without an object.
  bool approach_clear = false;
};

/// Each fingertip is taken `distance` back from its contact along the contact's outward normal
/// (the object's surface normal when the contact has none and there is an object; else away from
/// the contacts' centroid, or towards the palm for a single contact), or, where that point cannot
/// be reached within the limits and clear of the object, along the first of 16 directions at 30°
/// and 60° from it that can; failing those, by the finger's own opening (its own variables moved
/// along the least-squares direction that takes the tip that way, within the limits: an
/// underactuated finger's tip follows its one curve) until the tip is `distance` from the contact.
/// The approach direction (the withdrawal's) is against `approach_axis_W` when given (the palm's
/// approach axis in world, the axis PlanOptions::approach constrains: the hand approaches along it),
/// else from the contacts' centroid towards the palm origin; or the first of the same cones about it
/// whose path is clear. `object` may be null.
[[nodiscard]] PreGrasp ComputePreGrasp(const HandModel& model, const Eigen::Isometry3d& X_WL, const Eigen::VectorXd& q,
                                       const std::vector<PreGraspContact>& contacts, double distance,
                                       const GraspObject* object, double clearance,
                                       const std::optional<Eigen::Vector3d>& approach_axis_W = std::nullopt);

}  // namespace grasp
