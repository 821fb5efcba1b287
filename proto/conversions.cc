#include "conversions.h"

#include <google/protobuf/util/time_util.h>

#include <algorithm>
#include <cmath>
#include <limits>

namespace grasp::wire {

Eigen::Vector3d FromProto(const v1::Vector3& v) { return {v.x(), v.y(), v.z()}; }

v1::Vector3 ToProto(const Eigen::Vector3d& v) {
  v1::Vector3 out;
  out.set_x(v.x());
  out.set_y(v.y());
  out.set_z(v.z());
  return out;
}

Eigen::Isometry3d FromProto(const v1::Pose& pose) {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.translation() = FromProto(pose.position());
  if (pose.has_orientation()) {
    const v1::Quaternion& q = pose.orientation();
    X.linear() = Eigen::Quaterniond(q.w(), q.x(), q.y(), q.z()).normalized().toRotationMatrix();
  }
  return X;
}

v1::Pose ToProto(const Eigen::Isometry3d& X) {
  v1::Pose pose;
  *pose.mutable_position() = ToProto(Eigen::Vector3d(X.translation()));
  const Eigen::Quaterniond q(X.linear());
  v1::Quaternion* o = pose.mutable_orientation();
  o->set_x(q.x());
  o->set_y(q.y());
  o->set_z(q.z());
  o->set_w(q.w());
  return pose;
}

HandDescription FromProto(const v1::HandDescription& d, std::string urdf_text) {
  HandDescription out;
  out.id = d.id();
  out.urdf = std::move(urdf_text);
  out.palm_link = d.palm_link();
  for (const v1::FingerDescription& f : d.fingers())
    out.fingers.push_back({f.name(), f.tip_link(), FromProto(f.tip_offset()),
                           f.has_link_radius() ? std::optional<double>(f.link_radius()) : std::nullopt});
  for (const v1::JointCoupling& c : d.couplings())
    out.couplings.push_back({c.joint(), c.source_joint(), c.multiplier(), c.offset()});
  for (const v1::JointLimit& l : d.joint_limits())
    out.joint_limits.push_back({l.joint(), l.lower(), l.upper()});
  out.palm_frame = FromProto(d.palm_frame());
  return out;
}

GraspObject FromProto(const v1::GraspObject& object) {
  GraspObject out;
  for (const v1::ObjectShape& s : object.shapes()) {
    if (s.has_sphere()) {
      out.shapes.push_back(ObjectShape::Sphere(FromProto(s.sphere().center()), s.sphere().radius()));
    } else if (s.has_box()) {
      out.shapes.push_back(ObjectShape::Box(FromProto(s.box().pose()), FromProto(s.box().size())));
    } else if (s.has_capsule()) {
      out.shapes.push_back(
          ObjectShape::Capsule(FromProto(s.capsule().a()), FromProto(s.capsule().b()), s.capsule().radius()));
    }
  }
  return out;
}

PlanRequest FromProto(const v1::PlanGraspRequest& request, const HandModel& model) {
  PlanRequest out;
  for (const v1::Contact& c : request.contacts()) {
    ContactPoint p;
    p.finger = c.finger();
    p.p_WC = FromProto(c.position());
    if (c.has_normal()) p.n_W = FromProto(c.normal());
    out.contacts.push_back(p);
  }
  out.object = FromProto(request.object());
  out.options.object_clearance = request.options().object_clearance();
  // The optional fields left unset read 0 here, which the core takes as "its default" (derive
  // L_H, L_θ, k; no step bound; the solver's starts; the contacts' own length).
  if (request.has_human()) {
    out.human->X_WH = FromProto(request.human().palm_pose());
    out.human->finger_length = request.human().finger_length();
    out.human->reach = request.human().reach();
  } else {
    out.human.reset();  // an arm planner's request: the start is fitted to the contacts
  }
  const v1::PlanOptions& o = request.options();
  out.options.scale = o.scale();
  out.options.max_joint_step = o.max_joint_step();
  out.options.orientation =
      o.orientation_mode() == v1::ORIENTATION_MODE_FREE ? Orientation::kFree : Orientation::kFixed;
  out.options.max_orientation_change = o.max_orientation_change();
  switch (o.solver()) {
    case v1::SOLVER_IPOPT:
      out.options.solver = Solver::kIpopt;
      break;
    case v1::SOLVER_PENALTY:
      out.options.solver = Solver::kPenalty;
      break;
    case v1::SOLVER_SLSQP:
      out.options.solver = Solver::kSlsqp;
      break;
    case v1::SOLVER_INTERIOR_POINT:
      out.options.solver = Solver::kInteriorPoint;
      break;
    default:
      out.options.solver = Solver::kAuto;
      break;
  }
  if (o.has_time_budget()) {
    out.options.time_budget =
        std::chrono::nanoseconds(google::protobuf::util::TimeUtil::DurationToNanoseconds(o.time_budget()));
  }
  out.options.num_starts = o.num_starts();
  out.options.max_grasps = o.has_max_grasps() ? o.max_grasps() : 1;
  if (o.has_pre_grasp_distance()) out.options.pre_grasp_distance = o.pre_grasp_distance();
  out.options.certify = o.certify();
  if (o.has_optimality_tolerance()) out.options.optimality_tolerance = o.optimality_tolerance();
  if (o.has_max_bound_boxes()) out.options.max_bound_boxes = o.max_bound_boxes();
  if (o.min_grasp_separation().has_position())
    out.options.min_grasp_separation_position = o.min_grasp_separation().position();
  if (o.min_grasp_separation().has_orientation())
    out.options.min_grasp_separation_orientation = o.min_grasp_separation().orientation();
  if (o.has_palm_region())
    out.options.palm_region = PalmRegion{FromProto(o.palm_region().lower()), FromProto(o.palm_region().upper())};
  if (o.has_approach()) {
    ApproachCone cone;
    cone.direction = FromProto(o.approach().direction());
    cone.max_angle = o.approach().max_angle();
    if (o.approach().has_palm_axis()) cone.palm_axis = FromProto(o.approach().palm_axis());
    out.options.approach = cone;
  }
  if (o.has_warm_start()) {
    WarmStart warm;
    warm.p_WL = FromProto(o.warm_start().palm_pose().position());
    warm.R_WL = FromProto(o.warm_start().palm_pose()).linear();
    warm.q = model.MidRangeVariables();
    for (const v1::JointState& j : o.warm_start().joints()) {
      const int index = model.FindJoint(j.name());
      if (index >= 0 && model.variable_joint(model.joints()[index].variable) == index)
        warm.q[model.joints()[index].variable] = j.position();
    }
    out.options.warm_start = warm;
  }
  return out;
}

v1::PlanStatus ToProto(PlanStatus status) {
  switch (status) {
    case PlanStatus::kOptimal:
      return v1::PLAN_STATUS_OPTIMAL;
    case PlanStatus::kFeasible:
      return v1::PLAN_STATUS_FEASIBLE;
    case PlanStatus::kUnreachable:
      return v1::PLAN_STATUS_UNREACHABLE;
    case PlanStatus::kLimitsViolated:
      return v1::PLAN_STATUS_LIMITS_VIOLATED;
    case PlanStatus::kIncomplete:
      return v1::PLAN_STATUS_INCOMPLETE;
    case PlanStatus::kColliding:
      return v1::PLAN_STATUS_COLLIDING;
  }
  return v1::PLAN_STATUS_UNSPECIFIED;
}

v1::Termination ToProto(Termination termination) {
  switch (termination) {
    case Termination::kConverged:
      return v1::TERMINATION_CONVERGED;
    case Termination::kTimeBudget:
      return v1::TERMINATION_TIME_BUDGET;
    case Termination::kCancelled:
      return v1::TERMINATION_CANCELLED;
    case Termination::kIterationLimit:
      return v1::TERMINATION_ITERATION_LIMIT;
    case Termination::kSolverFailure:
      return v1::TERMINATION_SOLVER_FAILURE;
  }
  return v1::TERMINATION_UNSPECIFIED;
}

void JointStatesToProto(const HandModel& model, const Eigen::VectorXd& theta,
                        google::protobuf::RepeatedPtrField<v1::JointState>* out) {
  for (int i = 0; i < model.num_joints(); ++i) {
    const Joint& j = model.joints()[i];
    v1::JointState* s = out->Add();
    s->set_name(j.name);
    s->set_position(theta[i]);
    s->set_dexterity(JointDexterity(theta[i], j.lower, j.upper));
    s->set_lower(j.lower);
    s->set_upper(j.upper);
    s->set_limit_violation(std::max({0.0, theta[i] - j.upper, j.lower - theta[i]}));
  }
}

namespace {

// The fingers of a grasp whose dexterity `report` is, and the least clearance of its links (+∞
// without an object).
double FingersToProto(const HandModel& model, const DexterityReport& report,
                      const std::vector<FingerOutcome>& fingers, const std::vector<FingerClearance>& clearances,
                      google::protobuf::RepeatedPtrField<v1::FingerResult>* out_fingers) {
  for (const FingerOutcome& f : fingers) {
    v1::FingerResult* out = out_fingers->Add();
    out->set_name(f.name);
    *out->mutable_tip_position() = ToProto(f.p_WT);
    out->set_residual(f.residual);
    out->set_reached(f.reached);
    const FingerMeasures& m = report.fingers[model.FindFinger(f.name)];
    out->set_manipulability(m.manipulability);
    out->set_inverse_condition_number(m.inverse_condition_number);
    if (f.clearance && std::isfinite(*f.clearance)) out->set_clearance(*f.clearance);
  }
  double least = std::numeric_limits<double>::infinity();
  for (const FingerClearance& c : clearances) least = std::min(least, c.clearance);
  return least;
}

void PreGraspToProto(const HandModel& model, const PreGrasp& g, v1::PreGrasp* out) {
  JointStatesToProto(model, g.theta, out->mutable_joints());
  *out->mutable_approach_direction() = ToProto(g.approach_direction);
  out->set_reached(g.reached);
  out->set_approach_clear(g.approach_clear);
  for (const Eigen::Vector3d& p : g.p_WT) *out->add_tip_positions() = ToProto(p);
}

}  // namespace

void ToProto(const HandModel& model, const PlanResult& r, v1::PlanGraspResponse* response) {
  response->set_status(ToProto(r.status));
  *response->mutable_palm_pose() = ToProto(r.X_WL);
  *response->mutable_initial_palm_pose() = ToProto(r.X_WL_initial);
  response->set_dexterity(r.dexterity);
  response->set_initial_dexterity(r.initial_dexterity);
  response->set_hand_id(model.id());
  response->set_orientation_change(r.orientation_change);
  JointStatesToProto(model, r.theta, response->mutable_joints());
  JointStatesToProto(model, r.theta_initial, response->mutable_initial_joints());
  if (r.limiting_joint >= 0) response->set_limiting_joint(model.joints()[r.limiting_joint].name);
  const double least =
      FingersToProto(model, EvaluateDexterity(model, r.theta), r.fingers, r.clearances, response->mutable_fingers());
  if (std::isfinite(least)) response->set_clearance(least);
  if (r.pre_grasp) PreGraspToProto(model, *r.pre_grasp, response->mutable_pre_grasp());
  for (const GraspAlternative& a : r.alternatives) {
    v1::GraspAlternative* out = response->add_alternatives();
    out->set_status(ToProto(a.status));
    *out->mutable_palm_pose() = ToProto(a.X_WL);
    out->set_dexterity(a.dexterity);
    JointStatesToProto(model, a.theta, out->mutable_joints());
    if (a.limiting_joint >= 0) out->set_limiting_joint(model.joints()[a.limiting_joint].name);
    const double clearance =
        FingersToProto(model, EvaluateDexterity(model, a.theta), a.fingers, a.clearances, out->mutable_fingers());
    out->set_orientation_change(a.orientation_change);
    if (std::isfinite(clearance)) out->set_clearance(clearance);
    if (a.pre_grasp) PreGraspToProto(model, *a.pre_grasp, out->mutable_pre_grasp());
  }
  v1::SolveStats* stats = response->mutable_stats();
  stats->set_solver(r.stats.solver);
  stats->set_iterations(r.stats.iterations);
  stats->set_starts(r.stats.starts);
  stats->set_termination(ToProto(r.termination));
  *stats->mutable_solve_time() =
      google::protobuf::util::TimeUtil::NanosecondsToDuration(r.stats.solve_time.count());
  stats->set_scale(r.stats.scale);
  if (r.stats.dexterity_bound) {
    stats->set_dexterity_bound(*r.stats.dexterity_bound);
    if (std::isfinite(r.stats.optimality_gap)) stats->set_optimality_gap(r.stats.optimality_gap);
    stats->set_certified(r.stats.certified);
    stats->set_bound_boxes(r.stats.bound_boxes);
    for (const std::string& f : r.stats.unreachable_fingers) stats->add_unreachable_fingers(f);
    stats->set_unreachable_together(r.stats.unreachable_together);
  }
  response->set_message(r.message);
}

GraspToEvaluate FromProto(const v1::EvaluateDexterityRequest& request, const HandModel& model) {
  GraspToEvaluate out;
  if (request.has_palm_pose()) {
    out.X_WL = FromProto(request.palm_pose());
    for (const v1::Contact& c : request.contacts())
      out.contacts.push_back({model.FindFinger(c.finger()), FromProto(c.position())});
  } else {
    out.theta.resize(model.num_joints());
    for (const v1::JointState& j : request.joints()) out.theta[model.FindJoint(j.name())] = j.position();
  }
  if (request.object().shapes_size() > 0) out.object = FromProto(request.object());
  return out;
}

void ToProto(const HandModel& model, const GraspEvaluation& e, v1::EvaluateDexterityResponse* response) {
  response->set_dexterity(e.report.dexterity);
  response->set_within_limits(e.report.within_limits);
  if (e.report.limiting_joint >= 0)
    response->set_limiting_joint(model.joints()[e.report.limiting_joint].name);
  JointStatesToProto(model, e.theta, response->mutable_joints());
  const double least = FingersToProto(model, e.report, e.fingers, e.clearances, response->mutable_fingers());
  if (std::isfinite(least)) response->set_clearance(least);
}

void HandInfoToProto(const HandModel& model, const std::string& source, v1::HandInfo* info) {
  info->set_id(model.id());
  info->set_palm_link(model.palm_link());
  info->set_straight_finger_length(model.straight_finger_length());
  info->set_source(source);
  for (const Finger& f : model.fingers()) {
    v1::FingerInfo* fi = info->add_fingers();
    fi->set_name(f.name);
    for (int j : f.chain) fi->add_joints(model.joints()[j].name);
    fi->set_link_radius(f.link_radius);
  }
  for (const CollisionBody& b : model.bodies()) {
    v1::CollisionBodyInfo* bi = info->add_bodies();
    bi->set_link(b.link);
    if (b.joint >= 0) bi->set_joint(model.joints()[b.joint].name);
    *bi->mutable_pose() = ToProto(b.X_JB);
    switch (b.shape) {
      case BodyShape::kSphere:
        bi->set_shape(v1::BODY_SHAPE_SPHERE);
        break;
      case BodyShape::kBox:
        bi->set_shape(v1::BODY_SHAPE_BOX);
        break;
      case BodyShape::kCylinder:
        bi->set_shape(v1::BODY_SHAPE_CYLINDER);
        break;
      case BodyShape::kCapsule:
        bi->set_shape(v1::BODY_SHAPE_CAPSULE);
        break;
    }
    bi->set_radius(b.radius);
    bi->set_length(b.length);
    if (b.shape == BodyShape::kBox) *bi->mutable_size() = ToProto(b.size);
    bi->set_stand_in(b.stand_in);
  }
  for (const std::string& w : model.warnings()) info->add_warnings(w);
  for (const Joint& j : model.joints()) {
    v1::JointInfo* ji = info->add_joints();
    ji->set_name(j.name);
    ji->set_type(j.type == JointType::kRevolute ? v1::JOINT_TYPE_REVOLUTE : v1::JOINT_TYPE_PRISMATIC);
    ji->set_lower(j.lower);
    ji->set_upper(j.upper);
    const Joint& owner = model.joints()[model.variable_joint(j.variable)];
    if (&owner != &j) {
      ji->set_source_joint(owner.name);
      ji->set_multiplier(j.multiplier);
      ji->set_offset(j.offset);
    }
  }
}

GraspQualityOptions FromProto(const v1::QualityOptions& options) {
  GraspQualityOptions o;
  o.friction = options.has_friction_coefficient() ? options.friction_coefficient() : 0.5;
  if (options.has_friction_cone_edges()) o.cone_edges = options.friction_cone_edges();
  o.model = options.contact_model() == v1::CONTACT_MODEL_SOFT_FINGER ? ContactModel::kSoftFinger
                                                                    : ContactModel::kPointWithFriction;
  o.torsional_friction = options.torsional_friction();
  o.characteristic_length = options.characteristic_length();  // unset: 0, the contacts' own
  return o;
}

bool QualityToProto(const google::protobuf::RepeatedPtrField<v1::Contact>& contacts,
                    const std::vector<bool>& reached, const v1::QualityOptions& options, v1::GraspQuality* out,
                    const GraspObject* object) {
  if (contacts.empty()) return false;
  const bool from_object = object != nullptr && !object->empty();
  for (const v1::Contact& c : contacts) {
    if (!c.has_normal() && !from_object) return false;
  }
  const GraspQualityOptions o = FromProto(options);
  std::vector<QualityContact> touched;
  for (int i = 0; i < contacts.size(); ++i) {
    if (!reached[i]) continue;
    const Eigen::Vector3d p = FromProto(contacts[i].position());
    Eigen::Vector3d n;
    if (contacts[i].has_normal()) {
      n = FromProto(contacts[i].normal());
    } else {
      (void)SignedDistance(*object, p, &n);
    }
    touched.push_back({p, n});
  }
  const GraspQuality q = EvaluateGraspQuality(touched, o);
  out->set_force_closure(q.force_closure);
  out->set_epsilon(q.epsilon);
  out->set_characteristic_length(q.characteristic_length);
  out->set_contacts(static_cast<int>(touched.size()));
  out->set_primitive_wrenches(q.primitive_wrenches);
  std::string message = q.message;
  if (touched.size() < static_cast<size_t>(contacts.size()))
    message += (message.empty() ? "" : "; ") + std::to_string(contacts.size() - touched.size()) +
               " contact(s) not reached, left out";
  out->set_message(message);
  return true;
}

}  // namespace grasp::wire
