#include "grasp/validate.h"

#include <cmath>
#include <sstream>
#include <unordered_set>
#include <utility>

#include "check.h"
#include "grasp/safe_text.h"

// Throws FieldError(field, <message-stream>) when `cond` is false.
#define GRASP_CHECK_FIELD(cond, field, msg)            \
  do {                                                 \
    if (!(cond)) {                                     \
      std::ostringstream grasp_field_os_;              \
      grasp_field_os_ << msg;                          \
      throw FieldError((field), grasp_field_os_.str()); \
    }                                                  \
  } while (false)

namespace grasp {

FieldError::FieldError(std::string field, std::string message)
    : std::invalid_argument(field + ": " + message), field_(std::move(field)), message_(std::move(message)) {}

namespace {

void CheckFinite(double value, const std::string& field) {
  GRASP_CHECK_FIELD(std::isfinite(value), field, "not finite");
}

// The requests of an arm planner (no human hand): nothing that belongs to the master–slave start.
void ValidateNoHuman(const PlanOptions& o) {
  const char* none = ": the request has no human hand (its palm pose is fitted to the contacts and every "
                     "orientation searched)";
  GRASP_CHECK_FIELD(o.scale == 0.0, "options.scale", "the human-to-robot scale of eq. (4)" << none);
  GRASP_CHECK_FIELD(o.max_orientation_change == 0.0, "options.max_orientation_change",
                    "bounds the turn from the human palm's orientation" << none);
  GRASP_CHECK_FIELD(o.solver != Solver::kPenalty, "options.solver",
                    "the penalty baseline needs the human hand (it keeps the human palm's orientation), and the "
                    "request has none");
}

void ValidateContacts(const HandModel& model, const std::vector<ContactPoint>& contacts) {
  GRASP_CHECK_FIELD(!contacts.empty(), "contacts", "expected at least one contact, got none");
  std::vector<std::string> fingers;
  for (const ContactPoint& c : contacts) fingers.push_back(c.finger);
  if (std::optional<FieldError> e = ContactFingersError(model, fingers)) throw *e;
  for (size_t i = 0; i < contacts.size(); ++i) {
    const std::string where = "contacts[" + std::to_string(i) + "]";
    CheckCoordinates(contacts[i].p_WC, where + ".position");
    if (contacts[i].n_W) CheckDirection(*contacts[i].n_W, where + ".normal");
  }
}

// A length of an object shape: finite, positive, at most kMaxObjectSize.
std::optional<FieldError> LengthError(double value, const std::string& field) {
  std::ostringstream s;
  if (!std::isfinite(value))
    s << "not finite";
  else if (!(value > 0.0))
    s << "expected > 0 m, got " << value;
  else if (value > kMaxObjectSize)
    s << "expected at most " << kMaxObjectSize << " m, got " << value;
  else
    return std::nullopt;
  return FieldError(field, s.str());
}

// One shape at `where` ("object.shapes[i]"), its fields named as the wire's oneof names them.
std::optional<FieldError> ShapeError(const ObjectShape& s, const std::string& where) {
  switch (s.kind) {
    case ObjectShape::Kind::kSphere:
      if (std::optional<FieldError> e = CoordinatesError(s.a, where + ".sphere.center")) return e;
      return LengthError(s.radius, where + ".sphere.radius");
    case ObjectShape::Kind::kCapsule: {
      if (std::optional<FieldError> e = CoordinatesError(s.a, where + ".capsule.a")) return e;
      if (std::optional<FieldError> e = CoordinatesError(s.b, where + ".capsule.b")) return e;
      if (!((s.b - s.a).norm() <= kMaxObjectSize)) {
        std::ostringstream m;
        m << "a segment longer than " << kMaxObjectSize << " m";
        return FieldError(where + ".capsule", m.str());
      }
      return LengthError(s.radius, where + ".capsule.radius");
    }
    case ObjectShape::Kind::kBox: {
      if (std::optional<FieldError> e = CoordinatesError(s.X_WB.translation(), where + ".box.pose.position")) return e;
      if (!(s.X_WB.linear().allFinite() && IsRotation(s.X_WB.linear())))
        return FieldError(where + ".box.pose.orientation", "not a rotation");
      for (int a = 0; a < 3; ++a)
        if (std::optional<FieldError> e = LengthError(2.0 * s.half_size[a], where + ".box.size." + "xyz"[a])) return e;
      return std::nullopt;
    }
  }
  return FieldError(where, "no shape: expected sphere, box or capsule");
}

void ValidateHuman(const PlanRequest& request) {
  if (!request.human) {
    ValidateNoHuman(request.options);
    return;
  }
  CheckCoordinates(request.human->X_WH.translation(), "human.palm_pose.position");
  GRASP_CHECK_FIELD(request.human->X_WH.linear().allFinite() && IsRotation(request.human->X_WH.linear()),
                    "human.palm_pose.orientation", "not a rotation");
}

void ValidateWarmStart(const HandModel& model, const WarmStart& w) {
  GRASP_CHECK_FIELD(w.q.size() == model.num_variables(), "options.warm_start",
                    "expected " << model.num_variables() << " hand variables, got " << w.q.size());
  CheckCoordinates(w.p_WL, "options.warm_start.palm_pose.position");
  GRASP_CHECK_FIELD(w.q.allFinite(), "options.warm_start.joints", "not finite");
  GRASP_CHECK_FIELD(w.q.size() == 0 || w.q.cwiseAbs().maxCoeff() <= kMaxCoordinate, "options.warm_start.joints",
                    "a position beyond " << kMaxCoordinate);
  GRASP_CHECK_FIELD(!w.R_WL || IsRotation(*w.R_WL), "options.warm_start.palm_pose.orientation", "not a rotation");
}

// How the solve runs: solver, starts, iterations, steps, orientation, budget.
void ValidateSolveOptions(const HandModel& model, const PlanOptions& o) {
  GRASP_CHECK_FIELD(o.num_starts >= 0 && o.num_starts <= kMaxStarts, "options.num_starts",
                    "expected 0 (default) to " << kMaxStarts << ", got " << o.num_starts);
  GRASP_CHECK_FIELD(o.max_iterations >= 1 && o.max_iterations <= 100000, "options.max_iterations",
                    "expected 1 to 100000, got " << o.max_iterations);
  if (o.warm_start) ValidateWarmStart(model, *o.warm_start);
  // The step rows scale by 1/max_joint_step: a bound below kMinJointStep (a subnormal, say) would
  // make them infinite.
  GRASP_CHECK_FIELD(std::isfinite(o.max_joint_step) && (o.max_joint_step == 0.0 || o.max_joint_step >= kMinJointStep),
                    "options.max_joint_step",
                    "expected 0 (none) or a bound >= " << kMinJointStep << ", got " << o.max_joint_step);
  CheckFinite(o.max_orientation_change, "options.max_orientation_change");
  GRASP_CHECK_FIELD(o.max_orientation_change >= 0.0 && o.max_orientation_change <= kMaxOrientationChange,
                    "options.max_orientation_change",
                    "expected 0 to " << kMaxOrientationChange
                                     << " rad (the bound's parametrisation is singular at pi), got "
                                     << o.max_orientation_change);
  GRASP_CHECK_FIELD(o.orientation == Orientation::kFixed || o.solver != Solver::kPenalty, "options.orientation_mode",
                    "a free orientation needs an NLP solver (the penalty baseline optimises the palm position only)");
  GRASP_CHECK_FIELD(!o.time_budget || o.time_budget->count() > 0, "options.time_budget",
                    "expected a positive duration, got " << o.time_budget->count() << " ns");
  CheckFinite(o.optimality_tolerance, "options.optimality_tolerance");
  GRASP_CHECK_FIELD(o.optimality_tolerance >= PlanOptions::kMinOptimalityTolerance && o.optimality_tolerance <= 1.0,
                    "options.optimality_tolerance",
                    "expected " << PlanOptions::kMinOptimalityTolerance << " to 1 (unset: "
                                << PlanOptions::kDefaultOptimalityTolerance << "), got " << o.optimality_tolerance);
  GRASP_CHECK_FIELD(o.max_bound_boxes >= 1 && o.max_bound_boxes <= PlanOptions::kMaxBoundBoxes,
                    "options.max_bound_boxes",
                    "expected 1 to " << PlanOptions::kMaxBoundBoxes << " (unset: " << PlanOptions::kDefaultBoundBoxes
                                     << "), got " << o.max_bound_boxes);
}

// What the answer must be: clear of the object, its pre-grasp, its alternatives.
void ValidateAnswerOptions(const PlanOptions& o) {
  CheckFinite(o.object_clearance, "options.object_clearance");
  GRASP_CHECK_FIELD(o.object_clearance >= 0.0 && o.object_clearance <= kMaxObjectClearance, "options.object_clearance",
                    "expected 0 to " << kMaxObjectClearance << " m, got " << o.object_clearance);
  CheckFinite(o.pre_grasp_distance, "options.pre_grasp_distance");
  GRASP_CHECK_FIELD(o.pre_grasp_distance >= 0.0 && o.pre_grasp_distance <= PlanOptions::kMaxPreGraspDistance,
                    "options.pre_grasp_distance",
                    "expected 0 (none) to " << PlanOptions::kMaxPreGraspDistance << " m, got " << o.pre_grasp_distance);
  GRASP_CHECK_FIELD(o.max_grasps >= 1 && o.max_grasps <= PlanOptions::kMaxGrasps, "options.max_grasps",
                    "expected 1 to " << PlanOptions::kMaxGrasps << " (unset: 1), got " << o.max_grasps);
  CheckFinite(o.min_grasp_separation_position, "options.min_grasp_separation.position");
  GRASP_CHECK_FIELD(o.min_grasp_separation_position >= 0.0 && o.min_grasp_separation_position <= 1.0,
                    "options.min_grasp_separation.position",
                    "expected 0 to 1 m, got " << o.min_grasp_separation_position);
  CheckFinite(o.min_grasp_separation_orientation, "options.min_grasp_separation.orientation");
  GRASP_CHECK_FIELD(o.min_grasp_separation_orientation >= 0.0 && o.min_grasp_separation_orientation <= M_PI,
                    "options.min_grasp_separation.orientation",
                    "expected 0 to pi rad, got " << o.min_grasp_separation_orientation);
}

// Where the palm may be: its region and its approach cone (both NLP rows).
void ValidatePalmOptions(const PlanOptions& o) {
  if (o.palm_region) {
    const PalmRegion& r = *o.palm_region;
    GRASP_CHECK_FIELD(o.solver != Solver::kPenalty, "options.palm_region",
                      "needs an NLP solver: SOLVER_PENALTY (the paper's baseline) has no rows for it");
    CheckCoordinates(r.lower, "options.palm_region.lower");
    CheckCoordinates(r.upper, "options.palm_region.upper");
    for (int a = 0; a < 3; ++a)
      GRASP_CHECK_FIELD(r.upper[a] - r.lower[a] >= kMinRegionSize, std::string("options.palm_region.upper.") + "xyz"[a],
                        "must exceed lower." << "xyz"[a] << " by at least " << kMinRegionSize << " m, got "
                                             << r.lower[a] << " to " << r.upper[a]);
  }
  if (o.approach) {
    const ApproachCone& a = *o.approach;
    GRASP_CHECK_FIELD(o.solver != Solver::kPenalty, "options.approach",
                      "needs an NLP solver: SOLVER_PENALTY (the paper's baseline) keeps the orientation fixed and "
                      "has no rows for it");
    CheckDirection(a.direction, "options.approach.direction");
    CheckFinite(a.max_angle, "options.approach.max_angle");
    GRASP_CHECK_FIELD(a.max_angle > 0.0 && a.max_angle <= M_PI, "options.approach.max_angle",
                      "expected more than 0 and at most pi rad, got " << a.max_angle);
    CheckDirection(a.palm_axis, "options.approach.palm_axis");
  }
}

}  // namespace

std::optional<FieldError> CoordinatesError(const Eigen::Vector3d& v, const std::string& field) {
  for (int a = 0; a < 3; ++a) {
    const std::string coordinate = field + "." + "xyz"[a];
    if (!std::isfinite(v[a])) return FieldError(coordinate, "not finite");
    if (std::abs(v[a]) > kMaxCoordinate) {
      std::ostringstream s;
      s << "expected at most " << kMaxCoordinate << " in magnitude, got " << v[a];
      return FieldError(coordinate, s.str());
    }
  }
  return std::nullopt;
}

std::optional<FieldError> DirectionError(const Eigen::Vector3d& v, const std::string& field) {
  if (std::optional<FieldError> e = CoordinatesError(v, field)) return e;
  if (!(v.norm() > 1e-9)) return FieldError(field, "expected a non-zero vector");
  return std::nullopt;
}

void CheckCoordinates(const Eigen::Vector3d& v, const std::string& field) {
  if (std::optional<FieldError> e = CoordinatesError(v, field)) throw *e;
}

void CheckDirection(const Eigen::Vector3d& v, const std::string& field) {
  if (std::optional<FieldError> e = DirectionError(v, field)) throw *e;
}

std::optional<FieldError> ContactFingersError(const HandModel& model, const std::vector<std::string>& fingers) {
  const auto quote = [](const std::string& name) { return "'" + SafeText(name, 64) + "'"; };
  std::unordered_set<std::string> seen;
  for (size_t i = 0; i < fingers.size(); ++i) {
    const std::string where = "contacts[" + std::to_string(i) + "].finger";
    if (model.FindFinger(fingers[i]) < 0) {
      std::string names;
      for (const Finger& f : model.fingers()) names += (names.empty() ? "" : ", ") + SafeText(f.name, 64);
      return FieldError(where, "unknown finger " + quote(fingers[i]) + " (hand " + quote(model.id()) + " has " +
                                   names + ")");
    }
    if (!seen.insert(fingers[i]).second) return FieldError(where, "finger " + quote(fingers[i]) + " has two contacts");
  }
  return std::nullopt;
}

std::optional<FieldError> ObjectError(const GraspObject& object) {
  if (object.shapes.size() > static_cast<size_t>(kMaxObjectShapes)) {
    std::ostringstream s;
    s << "at most " << kMaxObjectShapes << " shapes, got " << object.shapes.size();
    return FieldError("object.shapes", s.str());
  }
  for (size_t i = 0; i < object.shapes.size(); ++i)
    if (std::optional<FieldError> e = ShapeError(object.shapes[i], "object.shapes[" + std::to_string(i) + "]")) return e;
  return std::nullopt;
}

void ValidateObject(const GraspObject& object) {
  if (std::optional<FieldError> e = ObjectError(object)) throw *e;
}

void ValidateRequest(const HandModel& model, const PlanRequest& request) {
  ValidateContacts(model, request.contacts);
  ValidateHuman(request);
  ValidateSolveOptions(model, request.options);
  ValidateAnswerOptions(request.options);
  ValidatePalmOptions(request.options);
  ValidateObject(request.object);
}

}  // namespace grasp
