#pragma once

// The rules a plan request must keep, checked before any solve: each broken rule is a FieldError
// naming the field by its path in the wire contract (proto/graspplan/v1), e.g.
// "contacts[0].position.x", so that a client of graspd and a caller of PlanGrasp read the same
// message. The wire (proto/validation.h) checks only what exists only in the proto: enum values,
// repeated-field sizes, graspd's limits, quaternions and the hand source.

#include <Eigen/Core>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "grasp/hand_model.h"
#include "grasp/object.h"
#include "grasp/planner.h"

namespace grasp {

/// The largest magnitude of any coordinate a request carries (positions in metres, directions,
/// warm-start variables): finite but huge numbers (1e308) overflow the mapping, the solvers and the
/// residuals (non-finite answers, a limiting joint of -1).
inline constexpr double kMaxCoordinate = 1e6;
/// The largest object size (m): a radius, a box's edge, a capsule's length.
inline constexpr double kMaxObjectSize = 1000.0;

/// A malformed request: the field's path and what is wrong with it. what() is
/// "<field>: <message>"; derived from std::invalid_argument, which PlanGrasp has always thrown.
class FieldError : public std::invalid_argument {
 public:
  FieldError(std::string field, std::string message);
  /// The field's path, e.g. "contacts[0].position.x" or "options.max_grasps".
  [[nodiscard]] const std::string& field() const { return field_; }
  /// What is wrong with it, without the path.
  [[nodiscard]] const std::string& message() const { return message_; }

 private:
  std::string field_;
  std::string message_;
};

/// A position or direction at `field`: every coordinate finite and at most kMaxCoordinate in
/// magnitude; the error names the coordinate ("<field>.x"). None when it keeps the rule.
[[nodiscard]] std::optional<FieldError> CoordinatesError(const Eigen::Vector3d& v, const std::string& field);
/// A direction at `field`: CoordinatesError's rule, and not the zero vector.
[[nodiscard]] std::optional<FieldError> DirectionError(const Eigen::Vector3d& v, const std::string& field);
/// The contacts' fingers (fingers[i] that of contacts[i]): each a finger of `model`, none twice. A
/// name in the message is cut to 64 bytes and escaped (SafeText).
[[nodiscard]] std::optional<FieldError> ContactFingersError(const HandModel& model,
                                                            const std::vector<std::string>& fingers);
/// The object's shapes (PlanRequest::object): at most kMaxObjectShapes; each point within
/// kMaxCoordinate, each radius, edge and capsule length positive and at most kMaxObjectSize; a box's
/// orientation a rotation. The paths name the wire's fields ("object.shapes[2].box.size.x").
[[nodiscard]] std::optional<FieldError> ObjectError(const GraspObject& object);
/// The same rules, throwing the FieldError.
void CheckCoordinates(const Eigen::Vector3d& v, const std::string& field);
void CheckDirection(const Eigen::Vector3d& v, const std::string& field);

/// Everything PlanGrasp requires of `request` for `model`; throws the first FieldError.
void ValidateRequest(const HandModel& model, const PlanRequest& request);
/// ObjectError's rule, throwing the FieldError.
void ValidateObject(const GraspObject& object);

}  // namespace grasp
