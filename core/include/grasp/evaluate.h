#pragma once

// A given grasp evaluated: a hand posture (joint positions), or a palm pose with contacts that the
// fingers reach for by inverse kinematics; its dexterity, fingertips and, with an object, clearances.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <optional>
#include <vector>

#include "grasp/collision.h"
#include "grasp/dexterity.h"
#include "grasp/hand_model.h"
#include "grasp/inverse_kinematics.h"
#include "grasp/object.h"
#include "grasp/planner.h"

namespace grasp {

struct GraspToEvaluate {
  /// Without a palm pose: every joint's position (size num_joints).
  Eigen::VectorXd theta;
  /// With one: the fingers of `contacts` reach for them by SolveFingerIk at this pose, from IkSeed;
  /// every other finger is at its IkSeed posture.
  std::optional<Eigen::Isometry3d> X_WL;
  std::vector<FingerTarget> contacts;  ///< at most one per finger
  /// With one (a shape at least): every finger's clearance, in the frame of the tip positions.
  std::optional<GraspObject> object;
};

struct GraspEvaluation {
  Eigen::VectorXd theta;   ///< joint positions (size num_joints): the given ones, or the IK's
  DexterityReport report;  ///< at theta: DXT, per joint and per finger (manipulability, 1/cond)
  /// Per finger of the model (model order): its tip in world with a palm pose, in the palm link
  /// frame without; residual and reached for a finger with a contact (0 and false for the others);
  /// the clearance with an object.
  std::vector<FingerOutcome> fingers;
  /// With an object, per finger of the model (the contacting fingers' tip ends exempt); else empty.
  std::vector<FingerClearance> clearances;
};

/// Evaluates `grasp` on `model`. Throws std::invalid_argument if theta has the wrong size or a
/// non-finite entry, or a contact names no finger of the model; FieldError for an object that
/// breaks ObjectError's rule (grasp/validate.h).
[[nodiscard]] GraspEvaluation EvaluateGrasp(const HandModel& model, const GraspToEvaluate& grasp);

}  // namespace grasp
