#pragma once

// Request validation: every malformed request is answered INVALID_ARGUMENT with a message that
// starts with the field path, e.g. "contacts[2].position.x: not finite". The checks here are those
// of what exists only in the proto (presence, enum values, repeated-field sizes, quaternions, the
// hand source, graspd's RequestLimits) and run before any conversion; the rules of a plan are the
// core's (grasp/validate.h), checked by PlanGrasp on the converted request, whose FieldError
// ToStatus turns into the same INVALID_ARGUMENT.

#include <grpcpp/support/status.h>

#include <cstddef>
#include <string>

#include "grasp/hand_model.h"
#include "grasp/planner.h"
#include "grasp/validate.h"
#include "graspplan/v1/grasp_planner.pb.h"

namespace grasp::wire {

namespace v1 = ::graspplan::v1;

/// What one request may carry: graspd's limit flags (named in every message that applies one).
struct RequestLimits {
  int max_contacts = 32;  ///< --max-contacts: contacts of a request
  int max_fingers = 16;   ///< --max-fingers: fingers of an inline hand, entries of human.finger_map
  /// --max-joints: joints of an inline hand, its couplings and joint_limits entries, joint lists
  int max_joints = 128;
  std::size_t max_urdf_bytes = 1 << 20;  ///< --max-urdf-bytes: an inline hand's URDF text
  int max_starts = kMaxStarts;           ///< --max-starts: options.num_starts (≤ grasp::kMaxStarts)
  double max_time_budget_s = 60.0;       ///< --max-time-budget: options.time_budget
};

/// A FieldError of the core as the client sees it: INVALID_ARGUMENT "<field>: <message>".
[[nodiscard]] grpc::Status ToStatus(const FieldError& error);

/// A pose at `path`: its position's coordinates (CheckCoordinates) and, if set, a unit quaternion.
[[nodiscard]] grpc::Status ValidatePose(const v1::Pose& pose, const std::string& path);
/// The hand source alone (hand_id or an inline description; never urdf_file over the wire).
[[nodiscard]] grpc::Status ValidateHandSource(const v1::HandSource& hand, const RequestLimits& limits);
/// What a PlanGraspRequest carries that only the proto has (the rest is PlanGrasp's ValidateRequest).
[[nodiscard]] grpc::Status ValidatePlanRequest(const v1::PlanGraspRequest& request,
                                               const RequestLimits& limits);
/// A GraspObject (PlanGraspRequest.object, EvaluateDexterityRequest.object) at `path`: what only the
/// proto has (a shape in each oneof, a box's unit quaternion); its numbers are the core's
/// ObjectError, checked by PlanGrasp and EvaluateGrasp.
[[nodiscard]] grpc::Status ValidateObject(const v1::GraspObject& object, const std::string& path);
/// Contacts against the hand model: known, distinct fingers (the core's ContactFingersError).
[[nodiscard]] grpc::Status ValidateContactFingers(
    const google::protobuf::RepeatedPtrField<v1::Contact>& contacts, const HandModel& model);
/// Everything in an EvaluateDexterityRequest that does not need the hand model.
[[nodiscard]] grpc::Status ValidateEvaluateRequest(const v1::EvaluateDexterityRequest& request,
                                                   const RequestLimits& limits);
/// Joint list against the hand model: every joint exactly once, known names.
/// `path` names the list in messages ("joints", "options.warm_start.joints").
[[nodiscard]] grpc::Status ValidateJointStates(
    const google::protobuf::RepeatedPtrField<v1::JointState>& joints, const HandModel& model,
    const std::string& path = "joints");

}  // namespace grasp::wire
