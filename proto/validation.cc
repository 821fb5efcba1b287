#include "validation.h"

#include <cmath>
#include <sstream>
#include <unordered_set>

#include "conversions.h"
#include "grasp/grasp_quality.h"
#include "grasp/landmarks.h"
#include "grasp/planner.h"
#include "landmark_inputs.h"
#include "grasp/safe_text.h"

namespace grasp::wire {
namespace {

grpc::Status Invalid(const std::string& path, const std::string& reason) {
  return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, path + ": " + reason);
}

std::string Index(const std::string& path, int i) { return path + "[" + std::to_string(i) + "]"; }

// A name from the request (or an inline hand) quoted in a message: escaped and cut.
std::string Quote(const std::string& name) { return "'" + SafeText(name, 64) + "'"; }

// Expands to an early return of the first failed check.
#define GRASP_RETURN_IF_ERROR(expr)      \
  do {                                   \
    const grpc::Status status_ = (expr); \
    if (!status_.ok()) return status_;   \
  } while (false)

grpc::Status CheckFinite(double value, const std::string& path) {
  if (!std::isfinite(value)) return Invalid(path, "not finite");
  return grpc::Status::OK;
}

grpc::Status CheckNonNegative(double value, const std::string& path) {
  GRASP_RETURN_IF_ERROR(CheckFinite(value, path));
  if (value < 0.0) return Invalid(path, "expected >= 0, got " + std::to_string(value));
  return grpc::Status::OK;
}

// An optional field's value, set: finite and > 0; the message says what leaving it unset does.
grpc::Status CheckPositive(double value, const std::string& path, const std::string& unset) {
  GRASP_RETURN_IF_ERROR(CheckFinite(value, path));
  if (!(value > 0.0)) {
    std::ostringstream s;
    s << "expected > 0 (" << unset << "), got " << value;
    return Invalid(path, s.str());
  }
  return grpc::Status::OK;
}

// A position or direction: the core's rule (CheckCoordinates), as a status.
grpc::Status CheckVector(const v1::Vector3& v, const std::string& path) {
  if (const std::optional<FieldError> e = CoordinatesError(FromProto(v), path)) return ToStatus(*e);
  return grpc::Status::OK;
}

grpc::Status CheckQuaternion(const v1::Quaternion& q, const std::string& path) {
  GRASP_RETURN_IF_ERROR(CheckFinite(q.x(), path + ".x"));
  GRASP_RETURN_IF_ERROR(CheckFinite(q.y(), path + ".y"));
  GRASP_RETURN_IF_ERROR(CheckFinite(q.z(), path + ".z"));
  GRASP_RETURN_IF_ERROR(CheckFinite(q.w(), path + ".w"));
  const double norm = std::sqrt(q.x() * q.x() + q.y() * q.y() + q.z() * q.z() + q.w() * q.w());
  if (std::abs(norm - 1.0) > 1e-3) {
    std::ostringstream s;
    s << "not a unit quaternion (norm " << norm << ", expected 1 within 1e-3)";
    return Invalid(path, s.str());
  }
  return grpc::Status::OK;
}

// A pose's orientation, if set; its position is the core's to check (CheckCoordinates).
grpc::Status CheckOrientation(const v1::Pose& pose, const std::string& path) {
  if (pose.has_orientation()) return CheckQuaternion(pose.orientation(), path + ".orientation");
  return grpc::Status::OK;
}

grpc::Status CheckPose(const v1::Pose& pose, const std::string& path) {
  GRASP_RETURN_IF_ERROR(CheckVector(pose.position(), path + ".position"));
  return CheckOrientation(pose, path);
}

grpc::Status CheckContacts(const google::protobuf::RepeatedPtrField<v1::Contact>& contacts,
                           const RequestLimits& limits, bool required) {
  if (required && contacts.empty()) return Invalid("contacts", "expected at least one contact, got none");
  if (contacts.size() > limits.max_contacts) {
    return Invalid("contacts", "at most " + std::to_string(limits.max_contacts) + " contacts, got " +
                                   std::to_string(contacts.size()) + " (graspd --max-contacts)");
  }
  for (int i = 0; i < contacts.size(); ++i) {
    const v1::Contact& c = contacts[i];
    const std::string path = Index("contacts", i);
    if (c.finger().empty()) return Invalid(path + ".finger", "missing");
    if (!c.has_position()) return Invalid(path + ".position", "missing");
    if (const std::optional<FieldError> e = CoordinatesError(FromProto(c.position()), path + ".position"))
      return ToStatus(*e);
    if (c.has_normal()) {
      if (const std::optional<FieldError> e = DirectionError(FromProto(c.normal()), path + ".normal"))
        return ToStatus(*e);
    }
  }
  return grpc::Status::OK;
}

grpc::Status CheckQualityOptions(const v1::QualityOptions& q, int contacts, const std::string& path) {
  if (q.has_friction_coefficient()) {
    GRASP_RETURN_IF_ERROR(CheckNonNegative(q.friction_coefficient(), path + ".friction_coefficient"));
    if (q.friction_coefficient() > 100.0)
      return Invalid(path + ".friction_coefficient", "expected at most 100, got " + std::to_string(q.friction_coefficient()));
  }
  if (!v1::ContactModel_IsValid(q.contact_model()))
    return Invalid(path + ".contact_model", "unknown value " + std::to_string(q.contact_model()));
  if (q.has_friction_cone_edges() && (q.friction_cone_edges() < 3 || q.friction_cone_edges() > 64))
    return Invalid(path + ".friction_cone_edges",
                   "expected 3 to 64 (unset: 8), got " + std::to_string(q.friction_cone_edges()));
  GRASP_RETURN_IF_ERROR(CheckNonNegative(q.torsional_friction(), path + ".torsional_friction"));
  if (q.has_characteristic_length())
    GRASP_RETURN_IF_ERROR(CheckPositive(q.characteristic_length(), path + ".characteristic_length",
                                        "unset: the contacts' largest distance from their centroid"));
  for (const auto& [value, name] : {std::pair{q.torsional_friction(), ".torsional_friction"},
                                    std::pair{q.characteristic_length(), ".characteristic_length"}}) {
    if (value > 1e3) return Invalid(path + name, "expected at most 1000 m, got " + std::to_string(value));
  }
  const GraspQualityOptions o = FromProto(q);
  const int wrenches = PrimitiveWrenches(contacts, o);
  if (wrenches > kMaxPrimitiveWrenches) {
    return Invalid(path + ".friction_cone_edges",
                   std::to_string(contacts) + " contacts x " + std::to_string(o.cone_edges) + " edges" +
                       (o.model == ContactModel::kSoftFinger ? " x 2 (soft finger)" : "") + " = " +
                       std::to_string(wrenches) + " primitive wrenches, over the limit of " +
                       std::to_string(kMaxPrimitiveWrenches));
  }
  return grpc::Status::OK;
}

// What exists only in the proto: which shape the oneof holds, and a box's quaternion. The
// numbers are the core's rule (ObjectError), checked with the plan's or the evaluation's.
grpc::Status CheckShape(const v1::ObjectShape& shape, const std::string& path) {
  if (shape.shape_case() == v1::ObjectShape::SHAPE_NOT_SET)
    return Invalid(path, "no shape: expected sphere, box or capsule");
  if (shape.has_box()) return CheckOrientation(shape.box().pose(), path + ".box.pose");
  return grpc::Status::OK;
}

}  // namespace

grpc::Status ToStatus(const FieldError& error) {
  return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, error.what());
}

grpc::Status ValidatePose(const v1::Pose& pose, const std::string& path) { return CheckPose(pose, path); }

grpc::Status ValidateObject(const v1::GraspObject& object, const std::string& path) {
  for (int i = 0; i < object.shapes_size(); ++i)
    GRASP_RETURN_IF_ERROR(CheckShape(object.shapes(i), Index(path + ".shapes", i)));
  return grpc::Status::OK;
}

grpc::Status ValidateHandSource(const v1::HandSource& hand, const RequestLimits& limits) {
  switch (hand.source_case()) {
    case v1::HandSource::kHandId:
      if (hand.hand_id().empty()) return Invalid("hand.hand_id", "empty");
      return grpc::Status::OK;
    case v1::HandSource::kDescription:
      break;
    case v1::HandSource::SOURCE_NOT_SET:
      return Invalid("hand", "missing: expected hand_id or description");
  }
  const v1::HandDescription& d = hand.description();
  const std::string path = "hand.description";
  if (d.id().empty()) return Invalid(path + ".id", "missing");
  if (d.urdf_source_case() == v1::HandDescription::kUrdfFile)
    return Invalid(path + ".urdf_file", "not accepted over the wire: send the URDF text in urdf");
  if (d.urdf().empty()) return Invalid(path + ".urdf", "missing");
  if (d.urdf().size() > limits.max_urdf_bytes) {
    return Invalid(path + ".urdf", std::to_string(d.urdf().size()) + " bytes, over the limit of " +
                                       std::to_string(limits.max_urdf_bytes) + " (graspd --max-urdf-bytes)");
  }
  if (d.palm_link().empty()) return Invalid(path + ".palm_link", "missing");
  if (d.fingers().empty()) return Invalid(path + ".fingers", "expected at least one finger, got none");
  if (d.fingers_size() > limits.max_fingers) {
    return Invalid(path + ".fingers", "at most " + std::to_string(limits.max_fingers) + " fingers, got " +
                                          std::to_string(d.fingers_size()) + " (graspd --max-fingers)");
  }
  for (int i = 0; i < d.fingers_size(); ++i) {
    const std::string fp = Index(path + ".fingers", i);
    if (d.fingers(i).name().empty()) return Invalid(fp + ".name", "missing");
    if (d.fingers(i).tip_link().empty()) return Invalid(fp + ".tip_link", "missing");
    GRASP_RETURN_IF_ERROR(CheckVector(d.fingers(i).tip_offset(), fp + ".tip_offset"));
    if (d.fingers(i).has_link_radius()) {
      const double r = d.fingers(i).link_radius();
      GRASP_RETURN_IF_ERROR(CheckFinite(r, fp + ".link_radius"));
      if (r < 0.0 || r > 1.0) return Invalid(fp + ".link_radius", "expected 0 to 1 m, got " + std::to_string(r));
    }
  }
  if (d.couplings_size() > limits.max_joints) {
    return Invalid(path + ".couplings", "at most " + std::to_string(limits.max_joints) + " couplings, got " +
                                            std::to_string(d.couplings_size()) + " (graspd --max-joints)");
  }
  for (int i = 0; i < d.couplings_size(); ++i) {
    const std::string cp = Index(path + ".couplings", i);
    GRASP_RETURN_IF_ERROR(CheckFinite(d.couplings(i).multiplier(), cp + ".multiplier"));
    GRASP_RETURN_IF_ERROR(CheckFinite(d.couplings(i).offset(), cp + ".offset"));
  }
  if (d.joint_limits_size() > limits.max_joints) {
    return Invalid(path + ".joint_limits", "at most " + std::to_string(limits.max_joints) + " entries, got " +
                                               std::to_string(d.joint_limits_size()) + " (graspd --max-joints)");
  }
  for (int i = 0; i < d.joint_limits_size(); ++i) {
    const std::string lp = Index(path + ".joint_limits", i);
    GRASP_RETURN_IF_ERROR(CheckFinite(d.joint_limits(i).lower(), lp + ".lower"));
    GRASP_RETURN_IF_ERROR(CheckFinite(d.joint_limits(i).upper(), lp + ".upper"));
  }
  if (d.has_palm_frame()) GRASP_RETURN_IF_ERROR(CheckPose(d.palm_frame(), path + ".palm_frame"));
  return grpc::Status::OK;
}

namespace {

// A PlanGraspRequest's options: what only the proto has (set or unset, enum values, a Duration,
// graspd's limits); `landmarks` tells whether the human hand's lengths may be left to them.
grpc::Status CheckPlanOptions(const v1::PlanGraspRequest& request, const RequestLimits& limits, bool landmarks) {
  const v1::HumanHand& human = request.human();
  const v1::PlanOptions& o = request.options();
  if (o.has_scale())
    GRASP_RETURN_IF_ERROR(CheckPositive(o.scale(), "options.scale", "unset: derived from the human hand"));
  if (o.has_max_joint_step()) {
    GRASP_RETURN_IF_ERROR(CheckFinite(o.max_joint_step(), "options.max_joint_step"));
    if (!(o.max_joint_step() >= kMinJointStep)) {
      std::ostringstream s;
      s << "expected at least " << kMinJointStep << " (unset: no bound), got " << o.max_joint_step();
      return Invalid("options.max_joint_step", s.str());
    }
  }
  if (!request.has_human()) {
    // An arm planner's request: no master–slave start, so nothing that belongs to it.
    const std::string none = ": the request has no human hand (its palm pose is fitted to the contacts and every "
                             "orientation searched)";
    // ORIENTATION_MODE_UNSPECIFIED and FREE read the same to the core, which checks the rest.
    if (o.orientation_mode() == v1::ORIENTATION_MODE_FIXED)
      return Invalid("options.orientation_mode", "ORIENTATION_MODE_FIXED keeps the human palm's orientation" + none);
  } else if (!o.has_scale() && !landmarks && !(human.has_finger_length() && human.has_reach()))
    return Invalid("options.scale",
                   "unset, so k is derived from the human hand: give human.finger_length and human.reach, or "
                   "a scale");
  if (!v1::OrientationMode_IsValid(o.orientation_mode()))
    return Invalid("options.orientation_mode", "unknown value " + std::to_string(o.orientation_mode()));
  if (!v1::Solver_IsValid(o.solver()))
    return Invalid("options.solver", "unknown value " + std::to_string(o.solver()));
  if (o.has_time_budget()) {
    const auto& d = o.time_budget();
    const bool valid = d.seconds() >= 0 && d.nanos() >= 0 && d.nanos() < 1000000000;
    if (!valid) return Invalid("options.time_budget", "expected a non-negative duration");
    if (d.seconds() == 0 && d.nanos() == 0)
      return Invalid("options.time_budget", "zero: leave it unset for no budget");
    if (static_cast<double>(d.seconds()) + 1e-9 * d.nanos() > limits.max_time_budget_s)
      return Invalid("options.time_budget", "over the limit of " + std::to_string(limits.max_time_budget_s) +
                                                " s (graspd --max-time-budget)");
  }
  if (o.has_warm_start()) {
    if (!o.warm_start().has_palm_pose()) return Invalid("options.warm_start.palm_pose", "missing");
    GRASP_RETURN_IF_ERROR(CheckOrientation(o.warm_start().palm_pose(), "options.warm_start.palm_pose"));
    if (o.warm_start().joints_size() > limits.max_joints)
      return Invalid("options.warm_start.joints", "at most " + std::to_string(limits.max_joints) +
                                                      " joints, got " + std::to_string(o.warm_start().joints_size()) +
                                                      " (graspd --max-joints)");
  }
  if (o.has_num_starts() && (o.num_starts() < 1 || o.num_starts() > limits.max_starts))
    return Invalid("options.num_starts", "expected 1 to " + std::to_string(limits.max_starts) +
                                             " (unset: the solver's default), got " + std::to_string(o.num_starts()) +
                                             " (graspd --max-starts)");
  GRASP_RETURN_IF_ERROR(CheckQualityOptions(o.quality(), request.contacts_size(), "options.quality"));
  if (o.has_palm_region()) {
    if (!o.palm_region().has_lower()) return Invalid("options.palm_region.lower", "missing");
    if (!o.palm_region().has_upper()) return Invalid("options.palm_region.upper", "missing");
  }
  return grpc::Status::OK;
}

}  // namespace

grpc::Status ValidatePlanRequest(const v1::PlanGraspRequest& request, const RequestLimits& limits) {
  GRASP_RETURN_IF_ERROR(ValidateHandSource(request.hand(), limits));
  const v1::HumanHand& human = request.human();
  // With landmarks, the contacts, the palm pose and the lengths may be left to them.
  const bool landmarks = !human.landmarks().empty();
  GRASP_RETURN_IF_ERROR(CheckContacts(request.contacts(), limits, !landmarks));
  if (landmarks) {
    if (human.landmarks_size() != kNumLandmarks)
      return Invalid("human.landmarks", "expected the " + std::to_string(kNumLandmarks) +
                                            " MediaPipe hand landmarks, got " +
                                            std::to_string(human.landmarks_size()));
    for (int i = 0; i < human.landmarks_size(); ++i)
      GRASP_RETURN_IF_ERROR(CheckVector(human.landmarks(i), Index("human.landmarks", i)));
    if (human.has_landmarks_pose()) GRASP_RETURN_IF_ERROR(CheckPose(human.landmarks_pose(), "human.landmarks_pose"));
  } else if (human.has_landmarks_pose()) {
    return Invalid("human.landmarks_pose", "given without human.landmarks");
  }
  if (!v1::Handedness_IsValid(human.handedness()))
    return Invalid("human.handedness", "unknown value " + std::to_string(human.handedness()));
  if (human.finger_map_size() > limits.max_fingers)
    return Invalid("human.finger_map", "at most " + std::to_string(limits.max_fingers) + " entries, got " +
                                           std::to_string(human.finger_map_size()) + " (graspd --max-fingers)");
  for (const auto& [robot, person] : human.finger_map()) {
    const std::string path = "human.finger_map[\"" + SafeText(robot, 64) + "\"]";
    if (!landmarks) return Invalid("human.finger_map", "given without human.landmarks");
    if (robot.empty()) return Invalid("human.finger_map", "empty robot finger name");
    if (!HumanFingerFromProto(person))
      return Invalid(path, person == v1::HUMAN_FINGER_UNSPECIFIED
                               ? std::string("HUMAN_FINGER_UNSPECIFIED: name the human finger")
                               : "unknown value " + std::to_string(person));
  }
  if (request.has_human() && (!landmarks || human.has_palm_pose())) {
    if (!human.has_palm_pose()) return Invalid("human.palm_pose", "missing");
    GRASP_RETURN_IF_ERROR(CheckOrientation(human.palm_pose(), "human.palm_pose"));
  }
  if (human.has_finger_length())
    GRASP_RETURN_IF_ERROR(CheckPositive(human.finger_length(), "human.finger_length", "unset: from the landmarks"));
  if (human.has_reach()) GRASP_RETURN_IF_ERROR(CheckPositive(human.reach(), "human.reach", "unset: from the landmarks"));
  GRASP_RETURN_IF_ERROR(CheckPlanOptions(request, limits, landmarks));
  GRASP_RETURN_IF_ERROR(ValidateObject(request.object(), "object"));
  return grpc::Status::OK;
}

grpc::Status ValidateContactFingers(const google::protobuf::RepeatedPtrField<v1::Contact>& contacts,
                                    const HandModel& model) {
  std::vector<std::string> fingers;
  for (const v1::Contact& c : contacts) fingers.push_back(c.finger());
  if (const std::optional<FieldError> e = ContactFingersError(model, fingers)) return ToStatus(*e);
  return grpc::Status::OK;
}

grpc::Status ValidateEvaluateRequest(const v1::EvaluateDexterityRequest& request,
                                     const RequestLimits& limits) {
  GRASP_RETURN_IF_ERROR(ValidateHandSource(request.hand(), limits));
  GRASP_RETURN_IF_ERROR(CheckQualityOptions(request.quality(), request.contacts_size(), "quality"));
  GRASP_RETURN_IF_ERROR(ValidateObject(request.object(), "object"));
  const bool by_joints = !request.joints().empty();
  const bool by_pose = request.has_palm_pose() || !request.contacts().empty();
  if (by_joints && by_pose)
    return Invalid("joints", "give either joints, or palm_pose with contacts, not both");
  if (!by_joints && !by_pose) return Invalid("joints", "expected every joint, or palm_pose with contacts");
  if (by_joints) {
    if (request.joints_size() > limits.max_joints)
      return Invalid("joints", "at most " + std::to_string(limits.max_joints) + " joints, got " +
                                   std::to_string(request.joints_size()) + " (graspd --max-joints)");
    for (int i = 0; i < request.joints_size(); ++i) {
      if (request.joints(i).name().empty()) return Invalid(Index("joints", i) + ".name", "missing");
      GRASP_RETURN_IF_ERROR(CheckFinite(request.joints(i).position(), Index("joints", i) + ".position"));
    }
    return grpc::Status::OK;
  }
  if (!request.has_palm_pose())
    return Invalid("palm_pose", "missing (contacts need the palm pose to solve at)");
  GRASP_RETURN_IF_ERROR(CheckPose(request.palm_pose(), "palm_pose"));
  return CheckContacts(request.contacts(), limits, true);
}

grpc::Status ValidateJointStates(const google::protobuf::RepeatedPtrField<v1::JointState>& joints,
                                 const HandModel& model, const std::string& path) {
  std::vector<bool> given(model.num_joints(), false);
  for (int i = 0; i < joints.size(); ++i) {
    const int j = model.FindJoint(joints[i].name());
    if (j < 0)
      return Invalid(Index(path, i) + ".name",
                     "unknown joint " + Quote(joints[i].name()) + " of hand " + Quote(model.id()));
    if (given[j]) return Invalid(Index(path, i) + ".name", "joint " + Quote(joints[i].name()) + " given twice");
    GRASP_RETURN_IF_ERROR(CheckFinite(joints[i].position(), Index(path, i) + ".position"));
    given[j] = true;
  }
  for (int j = 0; j < model.num_joints(); ++j)
    if (!given[j])
      return Invalid(path, "missing joint " + Quote(model.joints()[j].name) + " (every joint must be given)");
  return grpc::Status::OK;
}

}  // namespace grasp::wire
