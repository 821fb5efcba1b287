#include "grasp_problem.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>

#include "check.h"

namespace grasp {
namespace {

// A start's rotation parameter is kept within this fraction of the bound, and its palm position
// within this fraction of the region's half-size (Pack).
constexpr double kStartInside = 0.99;
// The least object slack a start gets (scaled by 1/ℓ: 1e-2 ℓ, 1.6 mm for bh3).
constexpr double kStartSlack = 1e-2;
// Central-difference step of the object rows' second derivatives (m, rad or the rotation
// parameter's unit): truncation ~h²·d''' and rounding ~ε/h both far below the solvers' tolerances.
constexpr double kDifferenceStep = 1e-6;

// Q(v)·b and its derivatives in v, with w = √(1 − vᵀv) (grasp_problem.h):
//   Q(v)·b = (1 − 2vᵀv)·b + 2v·(vᵀb) + 2w·(v × b).
Eigen::Vector3d RotationDerivative(const Eigen::Vector3d& v, double w, int i, const Eigen::Vector3d& b) {
  const Eigen::Vector3d e = Eigen::Vector3d::Unit(i);
  const double w_i = -v[i] / w;
  return -4.0 * v[i] * b + 2.0 * e * v.dot(b) + 2.0 * v * b[i] + 2.0 * w_i * v.cross(b) + 2.0 * w * e.cross(b);
}

Eigen::Vector3d RotationSecondDerivative(const Eigen::Vector3d& v, double w, int i, int j,
                                         const Eigen::Vector3d& b) {
  const Eigen::Vector3d e_i = Eigen::Vector3d::Unit(i), e_j = Eigen::Vector3d::Unit(j);
  const double delta = i == j ? 1.0 : 0.0;
  const double w_i = -v[i] / w, w_j = -v[j] / w;
  const double w_ij = -delta / w - v[i] * v[j] / (w * w * w);
  return -4.0 * delta * b + 2.0 * e_i * b[j] + 2.0 * e_j * b[i] + 2.0 * w_ij * v.cross(b) +
         2.0 * w_i * e_j.cross(b) + 2.0 * w_j * e_i.cross(b);
}

Eigen::Matrix3d RotationOf(const Eigen::Vector3d& v, double w) {
  Eigen::Matrix3d cross;
  cross << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return (1.0 - 2.0 * v.squaredNorm()) * Eigen::Matrix3d::Identity() + 2.0 * v * v.transpose() + 2.0 * w * cross;
}

}  // namespace

GraspProblem::GraspProblem(const HandModel& model, const Eigen::Matrix3d& R_ref,
                           const std::vector<FingerTarget>& targets, const Eigen::VectorXd& q_fixed,
                           const GraspProblemOptions& options)
    : model_(model),
      R_ref_(R_ref),
      R_(R_ref),
      targets_(targets),
      x_of_var_(model.num_variables(), -1),
      q_(q_fixed),
      theta_(model.num_joints()),
      theta_fk_(Eigen::VectorXd::Constant(model.num_joints(), std::numeric_limits<double>::quiet_NaN())),
      finger_moved_(model.fingers().size(), true),
      fk_(targets.size(), FingerKinematics(model)),
      J_q_(targets.size(), Eigen::Matrix3Xd(3, model.num_variables())),
      H_chain_(model.max_chain_length(), model.max_chain_length()) {
  const Eigen::VectorXd* q_ref = options.q_ref;
  const double step = options.step, orientation_bound = options.orientation_bound;
  const PalmConstraint* palm = options.palm;
  GRASP_CHECK_LOGIC(q_fixed.size() == model.num_variables(), "q_fixed has the wrong size");
  GRASP_CHECK_LOGIC(orientation_bound >= 0.0 && orientation_bound <= kMaxOrientationChange,
                    "orientation bound " << orientation_bound << " outside [0, " << kMaxOrientationChange << "]");
  if (q_ref != nullptr && step > 0.0) {
    GRASP_CHECK_LOGIC(q_ref->size() == model.num_variables(), "q_ref has the wrong size");
    q_ref_ = *q_ref;
    step_ = step;
  }
  if (orientation_bound > 0.0) {
    orientation_bound_ = orientation_bound;
    max_v_ = std::sin(0.5 * orientation_bound);
    q0_ = 7;
  }
  if (palm != nullptr && palm->region) {
    region_ = true;
    region_centre_ = 0.5 * (palm->region->lower + palm->region->upper);
    region_inverse_half_ = (0.5 * (palm->region->upper - palm->region->lower)).cwiseInverse();
    GRASP_CHECK_LOGIC(region_inverse_half_.allFinite() && (region_inverse_half_.array() > 0.0).all(),
                      "palm region without extent");
  }
  if (palm != nullptr && palm->approach && orientation_bound > 0.0 && palm->cos_max_angle > -1.0) {
    approach_ = true;
    approach_direction_ = palm->direction;
    approach_axis_L_ = palm->axis_L;
    approach_cos_ = palm->cos_max_angle;
  }
  AssignVariables();
  if (options.object != nullptr && options.object->object != nullptr && !options.object->object->empty())
    BuildObjectRows(*options.object);
  Layout();
  BuildJacobianStructure();
  BuildHessianStructure();
}

// x slots of the variables that move a targeted finger (in variable order, from q0_), and the
// joints they drive (the dexterity rows).
void GraspProblem::AssignVariables() {
  for (const FingerTarget& t : targets_)
    for (int v : model_.fingers()[t.finger].variables) x_of_var_[v] = 0;
  for (int v = 0; v < model_.num_variables(); ++v) {
    if (x_of_var_[v] == 0) {
      x_of_var_[v] = q0_ + static_cast<int>(active_.size());
      active_.push_back(v);
    }
  }
  for (int i = 0; i < model_.num_joints(); ++i)
    if (x_of_var_[model_.joints()[i].variable] >= 0) dex_joints_.push_back(i);
  sigma0_ = q0_ + static_cast<int>(active_.size());
}

// One row per link capsule (its checked part non-empty) and shape; with bodies, one per body and
// shape, and the capsule rows of the distal links that touch the object.
void GraspProblem::BuildObjectRows(const ObjectConstraint& object) {
  GRASP_CHECK_LOGIC(object.contacting.size() == model_.fingers().size(), "contacting has the wrong size");
  object_ = object.object;
  clearance_ = object.clearance;
  inv_length_ = 1.0 / model_.characteristic_length();
  capsules_ = LinkCapsules(model_);
  const int num_shapes = static_cast<int>(object_->shapes.size());
  const auto add_capsule = [&](int c) {
    const double exempt = ExemptFraction(model_, capsules_[c], object.contacting[capsules_[c].finger]);
    if (exempt >= 1.0) return;
    std::vector<int> slots;
    for (int v : model_.fingers()[capsules_[c].finger].variables)
      if (x_of_var_[v] >= 0) slots.push_back(x_of_var_[v]);
    for (int s = 0; s < num_shapes; ++s)
      object_rows_.push_back({c, -1, s, exempt, slots, {}, {}, Eigen::Vector3d::Zero()});
  };
  body_rows_ = object.bodies && !model_.bodies().empty();
  if (body_rows_) {
    const auto& joints = model_.joints();
    const std::vector<bool> touching = TouchingDistalJoints(model_, object.contacting);
    for (int b = 0; b < static_cast<int>(model_.bodies().size()); ++b) {
      const int joint = model_.bodies()[b].joint;
      if (joint >= 0 && touching[joint]) continue;
      std::vector<int> slots;  // the active variables of the joint and its ancestors
      for (int a = joint; a >= 0; a = joints[a].parent)
        if (x_of_var_[joints[a].variable] >= 0) slots.push_back(x_of_var_[joints[a].variable]);
      std::sort(slots.begin(), slots.end());
      slots.erase(std::unique(slots.begin(), slots.end()), slots.end());
      for (int s = 0; s < num_shapes; ++s)
        object_rows_.push_back({-1, b, s, 0.0, slots, {}, {}, Eigen::Vector3d::Zero()});
    }
    for (int c = 0; c < static_cast<int>(capsules_.size()); ++c)
      if (object.contacting[capsules_[c].finger] && capsules_[c].distal(model_)) add_capsule(c);
  } else {
    for (int c = 0; c < static_cast<int>(capsules_.size()); ++c) add_capsule(c);
  }
  fk_all_.assign(model_.fingers().size(), FingerKinematics(model_));
  // The palm position and rotation move every row; a variable only the rows of what it moves.
  rows_of_slot_.assign(sigma0_, {});
  for (int r = 0; r < num_object_rows(); ++r) {
    for (int j = 0; j < q0_; ++j) rows_of_slot_[j].push_back(r);
    for (int slot : object_rows_[r].slots) rows_of_slot_[slot].push_back(r);
  }
  grad_plus_.resize(sigma0_);
  grad_minus_.resize(sigma0_);
  fd_hessian_.resize(sigma0_, sigma0_);
}


GraspProblem::RowCount GraspProblem::RowsOf(Family f) const {
  const int dexterity = 2 * static_cast<int>(dex_joints_.size());
  switch (f) {
    case kContacts: return {3 * num_targets(), 0};
    case kAngle: return {free_orientation() ? 1 : 0, 0};
    case kDexterity: return {0, dexterity};
    case kStep: return {0, num_step_rows()};
    case kObject: return {num_object_rows(), num_object_rows()};
    case kApproach: return {num_approach_rows(), num_approach_rows()};
    case kRegion: return {0, num_region_rows()};
    case kNumFamilies: break;
  }
  return {};
}

// Equality rows first (the back ends rely on it), each kind in the order of the table at the top of
// grasp_problem.h.
void GraspProblem::Layout() {
  constexpr Family kEqualityOrder[] = {kContacts, kAngle, kObject, kApproach};
  constexpr Family kInequalityOrder[] = {kDexterity, kStep, kObject, kApproach, kRegion};
  int row = 0;
  for (Family f : kEqualityOrder) {
    blocks_[f].equalities = {row, RowsOf(f).equalities};
    row += blocks_[f].equalities.count;
  }
  num_equalities_ = row;
  for (Family f : kInequalityOrder) {
    blocks_[f].inequalities = {row, RowsOf(f).inequalities};
    row += blocks_[f].inequalities.count;
  }
  num_g_ = row;
  for (int f = 0; f < kNumFamilies; ++f) {
    const Block& b = blocks_[f];
    const RowCount counts = RowsOf(static_cast<Family>(f));
    GRASP_CHECK_LOGIC(b.equalities.count == counts.equalities && b.inequalities.count == counts.inequalities,
                      "row family " << f << " has no place in the layout");
  }
}

// Each family's entries in family order; the values follow the same order (JacobianValues).
void GraspProblem::BuildJacobianStructure() {
  Entries entries;
  const auto place = [&](Family f, void (GraspProblem::*structure)(Entries&) const) {
    blocks_[f].entries.first = static_cast<int>(entries.size());
    (this->*structure)(entries);
    blocks_[f].entries.count = static_cast<int>(entries.size()) - blocks_[f].entries.first;
  };
  place(kContacts, &GraspProblem::ContactStructure);
  place(kAngle, &GraspProblem::AngleStructure);
  place(kDexterity, &GraspProblem::DexterityStructure);
  place(kStep, &GraspProblem::StepStructure);
  place(kObject, &GraspProblem::ObjectStructure);
  place(kApproach, &GraspProblem::ApproachStructure);
  place(kRegion, &GraspProblem::RegionStructure);
  for (const auto& [row, col] : entries) {
    jac_rows_.push_back(row);
    jac_cols_.push_back(col);
  }
}

// The Lagrangian's Hessian: pairs of active variables that move the same targeted finger (the
// contacts); with a free orientation the rotation parameters among themselves and with those
// variables, and u (the angle row); with an object every slot before the slacks.
void GraspProblem::BuildHessianStructure() {
  hess_index_ = Eigen::MatrixXi::Constant(num_x(), num_x(), -1);
  x_last_.resize(num_x() - 4);
  const auto add = [&](int a, int b) {
    const int r = std::max(a, b), c = std::min(a, b);
    if (hess_index_(r, c) < 0) {
      hess_index_(r, c) = static_cast<int>(hess_rows_.size());
      hess_rows_.push_back(r);
      hess_cols_.push_back(c);
    }
  };
  for (const FingerTarget& t : targets_) {
    const auto& vars = model_.fingers()[t.finger].variables;
    for (int a : vars)
      for (int b : vars) add(x_of_var_[a], x_of_var_[b]);
  }
  if (free_orientation()) {
    for (int i = 0; i < 3; ++i)  // the contacts', the angle row's and the approach row's
      for (int j = 0; j <= i; ++j) add(3 + i, 3 + j);
    add(6, 6);  // the angle row's
    for (const FingerTarget& t : targets_)
      for (int a : model_.fingers()[t.finger].variables)
        for (int i = 0; i < 3; ++i) add(x_of_var_[a], 3 + i);
  }
  // The object rows couple the palm position, the rotation and every active variable: dense over
  // slots [0, sigma0_) (the slack u of a free orientation included, where they add nothing).
  if (num_object_rows() > 0)
    for (int a = 0; a < sigma0_; ++a)
      for (int b = 0; b <= a; ++b) add(a, b);
}

Eigen::Matrix3d RotationFromParameter(const Eigen::Matrix3d& R_ref, const Eigen::Vector3d& v) {
  return R_ref * RotationOf(v, std::sqrt(std::max(0.0, 1.0 - v.squaredNorm())));
}

Eigen::Vector3d RotationParameter(const Eigen::Matrix3d& R_ref, const Eigen::Matrix3d& R) {
  Eigen::Quaterniond q(Eigen::Matrix3d(R_ref.transpose() * R));
  q.normalize();
  return q.w() >= 0.0 ? Eigen::Vector3d(q.vec()) : Eigen::Vector3d(-q.vec());
}

Eigen::Vector3d ClampRotationParameter(const Eigen::Vector3d& v, double bound) {
  const double most = std::sin(0.5 * bound);
  return v.norm() > most ? Eigen::Vector3d(v * (most / v.norm())) : v;
}

Eigen::Matrix3d GraspProblem::Orientation(const Eigen::Vector3d& v) const {
  return free_orientation() ? RotationFromParameter(R_ref_, v) : R_ref_;
}

Eigen::Vector3d GraspProblem::WithinBound(const Eigen::Vector3d& v) const {
  return free_orientation() ? ClampRotationParameter(v, orientation_bound_) : Eigen::Vector3d::Zero();
}

void GraspProblem::Pack(const PalmPoint& point, double* x) {
  for (int a = 0; a < 3; ++a) x[a] = point.p_WL[a];
  if (free_orientation()) {
    // Strictly inside the bound: on it the slack u is 0, where the angle row's derivative in u
    // vanishes, and a solve started there stays on the bound. A start beyond (or on) the bound is
    // moved to kStartInside of it.
    Eigen::Vector3d v = WithinBound(point.rotation);
    if (v.norm() > kStartInside * max_v_) v *= kStartInside * max_v_ / v.norm();
    for (int a = 0; a < 3; ++a) x[3 + a] = v[a];
    x[6] = std::sqrt(std::max(0.0, max_v_ * max_v_ - v.squaredNorm()));
  }
  for (size_t i = 0; i < active_.size(); ++i) x[q0_ + i] = point.q[active_[i]];
  if (region_) {
    // Only just inside (the planner's starts are already well inside; a warm start is kept as
    // nearly as it can be): strictly off the region rows' bounds.
    const Eigen::Vector3d p = ClampIntoBox(Eigen::Vector3d(x[0], x[1], x[2]), region_centre_,
                                           region_inverse_half_.cwiseInverse(), kStartInside);
    for (int a = 0; a < 3; ++a) x[a] = p[a];
  }
  x[num_x() - 1] = point.t;
  for (int r = 0; r < num_object_rows(); ++r) x[sigma0_ + r] = kStartSlack;
  if (approach_) {
    x[approach_slot()] = kStartSlack;
    Update(x);
    x[approach_slot()] = std::max(kStartSlack, ApproachMargin());
  }
  if (num_object_rows() == 0) return;
  Update(x);
  EvaluateObject(x);
  for (int r = 0; r < num_object_rows(); ++r) {
    x[sigma0_ + r] = std::max(kStartSlack, ObjectMargin(r) * inv_length_);
  }
}

void GraspProblem::Unpack(const double* x, PalmPoint& point) const {
  point.p_WL << x[0], x[1], x[2];
  point.rotation = free_orientation() ? Eigen::Vector3d(x[3], x[4], x[5]) : Eigen::Vector3d::Zero();
  point.q = q_;
  for (size_t i = 0; i < active_.size(); ++i) point.q[active_[i]] = x[q0_ + i];
  point.t = x[num_x() - 1];
}

void GraspProblem::Update(const double* x) {
  // Solvers ask for values, Jacobian and Hessian at the same point one after the other.
  // Only the rotation and joint variables matter (slots 3 .. num_x() − 2).
  const double* first = x + 3;
  const double* last = x + num_x() - 1;
  if (have_x_ && std::equal(first, last, x_last_.data())) return;
  std::copy(first, last, x_last_.data());
  have_x_ = true;
  for (size_t i = 0; i < active_.size(); ++i) q_[active_[i]] = x[q0_ + i];
  model_.JointPositions(q_, theta_);
  if (body_rows_) JointFrames(model_, theta_, X_LJ_);
  // Only the fingers whose joints moved are computed again (a finite-difference column of the
  // object Hessian moves one finger); every target's finger from fk_all_ when there is one.
  const auto& fingers = model_.fingers();
  for (size_t f = 0; f < fingers.size(); ++f) {
    bool moved = false;
    for (int joint : fingers[f].chain) moved = moved || !(theta_[joint] == theta_fk_[joint]);
    finger_moved_[f] = moved;
  }
  for (size_t f = 0; f < fk_all_.size(); ++f)
    if (finger_moved_[f]) ComputeFingerKinematics(model_, static_cast<int>(f), theta_, fk_all_[f]);
  for (int k = 0; k < num_targets(); ++k) {
    const int f = targets_[k].finger;
    if (!finger_moved_[f]) continue;
    if (fk_all_.empty())
      ComputeFingerKinematics(model_, f, theta_, fk_[k]);
    else
      fk_[k] = fk_all_[f];  // same buffer sizes: no allocation
    J_q_[k].setZero();
    AddVariableJacobian(model_, f, fk_[k], J_q_[k]);
  }
  for (size_t f = 0; f < fingers.size(); ++f)
    if (finger_moved_[f])
      for (int joint : fingers[f].chain) theta_fk_[joint] = theta_[joint];
  if (free_orientation()) {
    v_ << x[3], x[4], x[5];
    w_ = std::sqrt(1.0 - v_.squaredNorm());  // NaN beyond |v| = 1: no rotation there, and the solvers back off
    R_ = R_ref_ * RotationOf(v_, w_);
  }
}


// ---- Contacts: p_WL + R(v)·p_LT(q) − p_WC = 0, 3 rows per target.

void GraspProblem::ContactStructure(Entries& e) const {
  const int first = blocks_[kContacts].equalities.first;
  for (int k = 0; k < num_targets(); ++k) {
    for (int a = 0; a < 3; ++a) e.emplace_back(first + 3 * k + a, a);
    for (int i = 0; i < (free_orientation() ? 3 : 0); ++i)
      for (int a = 0; a < 3; ++a) e.emplace_back(first + 3 * k + a, 3 + i);
    for (int v : model_.fingers()[targets_[k].finger].variables)
      for (int a = 0; a < 3; ++a) e.emplace_back(first + 3 * k + a, x_of_var_[v]);
  }
}

void GraspProblem::ContactValues(const double* x, double* g) const {
  const Eigen::Vector3d p(x[0], x[1], x[2]);
  double* rows = g + blocks_[kContacts].equalities.first;
  for (int k = 0; k < num_targets(); ++k)
    Eigen::Map<Eigen::Vector3d>(rows + 3 * k) = p + R_ * fk_[k].p_LT - targets_[k].p_WC;
}

int GraspProblem::ContactJacobian(double* values) const {
  int e = 0;
  for (int k = 0; k < num_targets(); ++k) {
    for (int a = 0; a < 3; ++a) values[e++] = 1.0;
    for (int i = 0; i < (free_orientation() ? 3 : 0); ++i) {
      Eigen::Map<Eigen::Vector3d>(values + e) = R_ref_ * RotationDerivative(v_, w_, i, fk_[k].p_LT);
      e += 3;
    }
    for (int v : model_.fingers()[targets_[k].finger].variables) {
      Eigen::Map<Eigen::Vector3d>(values + e) = R_ * J_q_[k].col(v);
      e += 3;
    }
  }
  return e;
}

void GraspProblem::ContactHessian(const double* lambda, double* values) {
  const double* multipliers = lambda + blocks_[kContacts].equalities.first;
  for (int k = 0; k < num_targets(); ++k) {
    const Eigen::Map<const Eigen::Vector3d> lambda_W(multipliers + 3 * k);
    const Eigen::Vector3d lambda_L = R_.transpose() * lambda_W;
    const int finger = targets_[k].finger;
    const int n = fk_[k].size;
    ContractedFingertipHessian(fk_[k], model_, finger, lambda_L, H_chain_.topLeftCorner(n, n));
    const auto& chain = model_.fingers()[finger].chain;
    for (int c = 0; c < n; ++c) {
      const Joint& jc = model_.joints()[chain[c]];
      const int xc = x_of_var_[jc.variable];
      for (int d = 0; d < n; ++d) {
        const Joint& jd = model_.joints()[chain[d]];
        const int xd = x_of_var_[jd.variable];
        if (xc < xd) continue;  // lower triangle; equal variables take both (c, d) and (d, c)
        values[hess_index_(xc, xd)] += jc.multiplier * jd.multiplier * H_chain_(c, d);
      }
    }
    if (!free_orientation()) continue;
    // λᵀ R_ref ∂²(Q(v) p_LT)/∂v_i∂v_j and λᵀ R_ref ∂(Q(v) ∂p_LT/∂q_a)/∂v_i.
    const Eigen::Vector3d lambda_Q = R_ref_.transpose() * lambda_W;
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j <= i; ++j)
        values[hess_index_(3 + i, 3 + j)] += lambda_Q.dot(RotationSecondDerivative(v_, w_, i, j, fk_[k].p_LT));
    for (int v : model_.fingers()[finger].variables) {
      const Eigen::Vector3d column = J_q_[k].col(v);
      for (int i = 0; i < 3; ++i)
        values[hess_index_(x_of_var_[v], 3 + i)] += lambda_Q.dot(RotationDerivative(v_, w_, i, column));
    }
  }
}

// ---- Angle (free orientation): (vᵀv + u²) / sin²(b/2) − 1 = 0, one row.

void GraspProblem::AngleStructure(Entries& e) const {
  if (!free_orientation()) return;
  for (int c = 3; c < 7; ++c) e.emplace_back(blocks_[kAngle].equalities.first, c);
}

void GraspProblem::AngleValues(const double* x, double* g) const {
  if (free_orientation())
    g[blocks_[kAngle].equalities.first] = (v_.squaredNorm() + x[6] * x[6]) / (max_v_ * max_v_) - 1.0;
}

int GraspProblem::AngleJacobian(const double* x, double* values) const {
  if (!free_orientation()) return 0;
  const double scale = 2.0 / (max_v_ * max_v_);
  for (int a = 0; a < 3; ++a) values[a] = scale * v_[a];
  values[3] = scale * x[6];
  return 4;
}

void GraspProblem::AngleHessian(const double* lambda, double* values) const {
  if (!free_orientation()) return;
  const double angle_term = 2.0 * lambda[blocks_[kAngle].equalities.first] / (max_v_ * max_v_);
  for (int i = 0; i < 3; ++i) values[hess_index_(3 + i, 3 + i)] += angle_term;
  values[hess_index_(6, 6)] += angle_term;
}

// ---- Dexterity: t ± (θ_i − θ_m,i)/Δθ_i ≤ 1, 2 rows per joint driven by an active variable.

void GraspProblem::DexterityStructure(Entries& e) const {
  const int first = blocks_[kDexterity].inequalities.first;
  for (size_t d = 0; d < dex_joints_.size(); ++d) {
    const int x = x_of_var_[model_.joints()[dex_joints_[d]].variable];
    for (int s = 0; s < 2; ++s) {
      e.emplace_back(first + 2 * static_cast<int>(d) + s, x);
      e.emplace_back(first + 2 * static_cast<int>(d) + s, num_x() - 1);
    }
  }
}

void GraspProblem::DexterityValues(const double* x, double* g) const {
  double* rows = g + blocks_[kDexterity].inequalities.first;
  const double t = x[num_x() - 1];
  for (size_t d = 0; d < dex_joints_.size(); ++d) {
    const Joint& j = model_.joints()[dex_joints_[d]];
    const double s = (theta_[dex_joints_[d]] - j.mid()) / j.half_range();
    rows[2 * d] = t + s;
    rows[2 * d + 1] = t - s;
  }
}

int GraspProblem::DexterityJacobian(double* values) const {
  int e = 0;
  for (int joint : dex_joints_) {
    const Joint& j = model_.joints()[joint];
    const double ds = j.multiplier / j.half_range();
    values[e++] = ds;
    values[e++] = 1.0;
    values[e++] = -ds;
    values[e++] = 1.0;
  }
  return e;
}

// ---- Step (streams, step bound b about q_ref): ±(q_v − q_ref,v)/b ≤ 1, 2 rows per active variable.

void GraspProblem::StepStructure(Entries& e) const {
  for (int r = 0; r < num_step_rows(); ++r) e.emplace_back(blocks_[kStep].inequalities.first + r, q0_ + r / 2);
}

void GraspProblem::StepValues(const double* x, double* g) const {
  double* rows = g + blocks_[kStep].inequalities.first;
  for (int r = 0; r < num_step_rows(); r += 2) {
    const double u = (x[q0_ + r / 2] - q_ref_[active_[r / 2]]) / step_;
    rows[r] = u;
    rows[r + 1] = -u;
  }
}

int GraspProblem::StepJacobian(double* values) const {
  for (int r = 0; r < num_step_rows(); ++r) values[r] = (r % 2 == 0 ? 1.0 : -1.0) / step_;
  return num_step_rows();
}

// ---- Object: (d_r(x) − radius_r − clearance)/ℓ − σ_r = 0 per capsule and shape, and each slack's
// row 1 − σ_r ≤ 1.

void GraspProblem::ObjectStructure(Entries& e) const {
  const Block& b = blocks_[kObject];
  // The palm position, the rotation parameters, the finger's active variables, the slack.
  for (int r = 0; r < num_object_rows(); ++r) {
    const int row = b.equalities.first + r;
    for (int c = 0; c < (free_orientation() ? 6 : 3); ++c) e.emplace_back(row, c);
    for (int slot : object_rows_[r].slots) e.emplace_back(row, slot);
    e.emplace_back(row, sigma0_ + r);
  }
  for (int r = 0; r < num_object_rows(); ++r) e.emplace_back(b.inequalities.first + r, sigma0_ + r);
}

void GraspProblem::ObjectValues(const double* x, double* g) {
  if (num_object_rows() == 0) return;
  EvaluateObject(x);
  const Block& b = blocks_[kObject];
  for (int r = 0; r < num_object_rows(); ++r) {
    g[b.equalities.first + r] = ObjectMargin(r) * inv_length_ - x[sigma0_ + r];
    g[b.inequalities.first + r] = 1.0 - x[sigma0_ + r];
  }
}

int GraspProblem::ObjectJacobian(const double* x, double* values) {
  if (num_object_rows() == 0) return 0;
  EvaluateObject(x);
  int e = 0;
  for (int r = 0; r < num_object_rows(); ++r) {
    grad_plus_.setZero();
    AddObjectGradient(r, 1.0, grad_plus_);
    for (int c = 0; c < (free_orientation() ? 6 : 3); ++c) values[e++] = grad_plus_[c];
    for (int slot : object_rows_[r].slots) values[e++] = grad_plus_[slot];
    values[e++] = -1.0;
  }
  for (int r = 0; r < num_object_rows(); ++r) values[e++] = -1.0;
  return e;
}

void GraspProblem::EvaluateObject(const double* x, const std::vector<int>* rows) {
  const Eigen::Vector3d p(x[0], x[1], x[2]);
  const int count = rows != nullptr ? static_cast<int>(rows->size()) : num_object_rows();
  for (int i = 0; i < count; ++i) {
    ObjectRow& row = object_rows_[rows != nullptr ? (*rows)[i] : i];
    if (row.capsule < 0) {
      const CollisionBody& body = model_.bodies()[row.body];
      Eigen::Isometry3d X_WL = Eigen::Isometry3d::Identity();
      X_WL.linear() = R_;
      X_WL.translation() = p;
      row.body_hit = BodyDistance(PlaceBody(body, BodyPose(X_WL, X_LJ_, body)), object_->shapes[row.shape]);
      row.p_L = R_.transpose() * (row.body_hit.p_body - p);
      continue;
    }
    const LinkCapsule& c = capsules_[row.capsule];
    const FingerKinematics& fk = fk_all_[c.finger];
    const CentreLine line = CheckedCentreLine(p + R_ * ChainPoint(fk, c.from), p + R_ * ChainPoint(fk, c.to), row.exempt);
    row.hit = SegmentDistance(object_->shapes[row.shape], line.a, line.checked_b);
  }
}

Eigen::Vector3d GraspProblem::ChainPointDerivative(int f, int k, int c) const {
  const FingerKinematics& fk = fk_all_[f];
  if (k == fk.size) return fk.J_LT.col(c);
  if (c >= k) return Eigen::Vector3d::Zero();  // joint c turns or moves only what comes after its origin
  const Joint& j = model_.joints()[model_.fingers()[f].chain[c]];
  if (j.type == JointType::kPrismatic) return fk.w_L.col(c);
  return fk.w_L.col(c).cross(fk.p_LO.col(k) - fk.p_LO.col(c));
}

// d_r = sd(P(s*)) with P(s) = (1 − α)·A + α·B, α = s*·(1 − exempt): by the envelope theorem
// ∂d_r/∂x = n · ∂P/∂x at the closest point, n the shape's unit gradient there.
void GraspProblem::AddObjectGradient(int r, double weight, Eigen::Ref<Eigen::VectorXd> out) const {
  const ObjectRow& row = object_rows_[r];
  if (row.capsule < 0) {
    AddBodyGradient(row, weight * inv_length_ * row.body_hit.normal, out);
    return;
  }
  const LinkCapsule& c = capsules_[row.capsule];
  const FingerKinematics& fk = fk_all_[c.finger];
  const double alpha = row.hit.s * (1.0 - row.exempt);
  const Eigen::Vector3d n = weight * inv_length_ * row.hit.gradient;
  out.head<3>() += n;
  if (free_orientation()) {
    const Eigen::Vector3d P_L = (1.0 - alpha) * ChainPoint(fk, c.from) + alpha * ChainPoint(fk, c.to);
    const Eigen::Vector3d n_ref = R_ref_.transpose() * n;
    for (int i = 0; i < 3; ++i) out[3 + i] += n_ref.dot(RotationDerivative(v_, w_, i, P_L));
  }
  const Eigen::Vector3d n_L = R_.transpose() * n;
  const auto& chain = model_.fingers()[c.finger].chain;
  for (int k = 0; k < fk.size; ++k) {
    const Joint& j = model_.joints()[chain[k]];
    const int slot = x_of_var_[j.variable];
    if (slot < 0) continue;
    const Eigen::Vector3d dP =
        (1.0 - alpha) * ChainPointDerivative(c.finger, c.from, k) + alpha * ChainPointDerivative(c.finger, c.to, k);
    out[slot] += j.multiplier * n_L.dot(dP);
  }
}

// A body's row: d_r is the body's distance, and by the envelope theorem ∂d_r/∂x = n · ∂p_body/∂x,
// p_body held on the body (body_distance.h); a joint a among the body's joint and its ancestors
// moves it by w_a × (p_body − o_a) per radian (revolute) or w_a per metre (prismatic).
void GraspProblem::AddBodyGradient(const ObjectRow& row, const Eigen::Vector3d& n,
                                   Eigen::Ref<Eigen::VectorXd> out) const {
  out.head<3>() += n;
  if (free_orientation()) {
    const Eigen::Vector3d n_ref = R_ref_.transpose() * n;
    for (int i = 0; i < 3; ++i) out[3 + i] += n_ref.dot(RotationDerivative(v_, w_, i, row.p_L));
  }
  const Eigen::Vector3d n_L = R_.transpose() * n;
  const auto& joints = model_.joints();
  for (int a = model_.bodies()[row.body].joint; a >= 0; a = joints[a].parent) {
    const Joint& j = joints[a];
    const int slot = x_of_var_[j.variable];
    if (slot < 0) continue;
    const Eigen::Vector3d w = X_LJ_[a].linear() * j.axis_J;
    const Eigen::Vector3d dP =
        j.type == JointType::kPrismatic ? w : Eigen::Vector3d(w.cross(row.p_L - X_LJ_[a].translation()));
    out[slot] += j.multiplier * n_L.dot(dP);
  }
}

double GraspProblem::ObjectMargin(int r) const {
  const ObjectRow& row = object_rows_[r];
  if (row.capsule < 0) return row.body_hit.distance - clearance_;
  return row.hit.distance - capsules_[row.capsule].radius - clearance_;
}

// Σ_r λ_r ∇²d_r/ℓ by central differences of the exact gradients, symmetrised.
void GraspProblem::ObjectHessian(const double* x, const double* lambda, double* values) {
  const double* lambda_object = lambda + blocks_[kObject].equalities.first;
  if (std::all_of(lambda_object, lambda_object + num_object_rows(), [](double l) { return l == 0.0; })) return;
  x_shift_ = Eigen::Map<const Eigen::VectorXd>(x, num_x());
  // Column j: only the rows that depend on slot j change their gradient with it.
  const auto gradient = [&](const std::vector<int>& rows, Eigen::VectorXd& out) {
    Update(x_shift_.data());
    EvaluateObject(x_shift_.data(), &rows);
    out.setZero();
    for (int r : rows)
      if (lambda_object[r] != 0.0) AddObjectGradient(r, lambda_object[r], out);
  };
  for (int j = 0; j < sigma0_; ++j) {
    const std::vector<int>& rows = rows_of_slot_[j];
    if (rows.empty() || (free_orientation() && j == 6)) {  // u (the angle row's slack): no object row
      fd_hessian_.col(j).setZero();
      continue;
    }
    x_shift_[j] = x[j] + kDifferenceStep;
    gradient(rows, grad_plus_);
    x_shift_[j] = x[j] - kDifferenceStep;
    gradient(rows, grad_minus_);
    x_shift_[j] = x[j];
    fd_hessian_.col(j) = (grad_plus_ - grad_minus_) / (2.0 * kDifferenceStep);
  }
  Update(x);
  EvaluateObject(x);
  for (int a = 0; a < sigma0_; ++a)
    for (int b = 0; b <= a; ++b) values[hess_index_(a, b)] += 0.5 * (fd_hessian_(a, b) + fd_hessian_(b, a));
}

double GraspProblem::ApproachMargin() const {
  return approach_direction_.dot(R_ * approach_axis_L_) - approach_cos_;
}


// ---- Approach (free orientation, an approach cone): dᵀ R(v) b_L − cos α − σ_a = 0 and the slack's
// row 1 − σ_a ≤ 1.

void GraspProblem::ApproachStructure(Entries& e) const {
  if (!approach_) return;
  const Block& b = blocks_[kApproach];
  for (int c = 3; c < 6; ++c) e.emplace_back(b.equalities.first, c);
  e.emplace_back(b.equalities.first, approach_slot());
  e.emplace_back(b.inequalities.first, approach_slot());
}

void GraspProblem::ApproachValues(const double* x, double* g) const {
  if (!approach_) return;
  g[blocks_[kApproach].equalities.first] = ApproachMargin() - x[approach_slot()];
  g[blocks_[kApproach].inequalities.first] = 1.0 - x[approach_slot()];
}

int GraspProblem::ApproachJacobian(double* values) const {
  if (!approach_) return 0;
  const Eigen::Vector3d d_ref = R_ref_.transpose() * approach_direction_;
  for (int i = 0; i < 3; ++i) values[i] = d_ref.dot(RotationDerivative(v_, w_, i, approach_axis_L_));
  values[3] = -1.0;
  values[4] = -1.0;
  return 5;
}

void GraspProblem::ApproachHessian(const double* lambda, double* values) const {
  const double multiplier = approach_ ? lambda[blocks_[kApproach].equalities.first] : 0.0;
  if (multiplier == 0.0) return;
  // λ dᵀ R_ref ∂²(Q(v) b_L)/∂v_i∂v_j
  const Eigen::Vector3d d_ref = multiplier * (R_ref_.transpose() * approach_direction_);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j <= i; ++j)
      values[hess_index_(3 + i, 3 + j)] += d_ref.dot(RotationSecondDerivative(v_, w_, i, j, approach_axis_L_));
}

// ---- Region (a palm region): ±(p_WL,a − c_a)/h_a ≤ 1, 2 rows per axis.

void GraspProblem::RegionStructure(Entries& e) const {
  for (int r = 0; r < num_region_rows(); ++r) e.emplace_back(blocks_[kRegion].inequalities.first + r, r / 2);
}

void GraspProblem::RegionValues(const double* x, double* g) const {
  double* rows = g + blocks_[kRegion].inequalities.first;
  for (int r = 0; r < num_region_rows(); r += 2) {
    const double u = (x[r / 2] - region_centre_[r / 2]) * region_inverse_half_[r / 2];
    rows[r] = u;
    rows[r + 1] = -u;
  }
}

int GraspProblem::RegionJacobian(double* values) const {
  for (int r = 0; r < num_region_rows(); ++r) values[r] = (r % 2 == 0 ? 1.0 : -1.0) * region_inverse_half_[r / 2];
  return num_region_rows();
}

// ---- The whole problem: every family in turn.

void GraspProblem::ConstraintBounds(double* g_l, double* g_u, double infinity) const {
  for (int r = 0; r < num_equalities(); ++r) g_l[r] = g_u[r] = 0.0;
  for (int r = num_equalities(); r < num_g(); ++r) {
    g_l[r] = -infinity;
    g_u[r] = 1.0;
  }
}

void GraspProblem::Constraints(const double* x, double* g) {
  Update(x);
  ContactValues(x, g);
  AngleValues(x, g);
  DexterityValues(x, g);
  StepValues(x, g);
  ApproachValues(x, g);
  RegionValues(x, g);
  ObjectValues(x, g);
}

void GraspProblem::JacobianStructure(int* rows, int* cols) const {
  std::copy(jac_rows_.begin(), jac_rows_.end(), rows);
  std::copy(jac_cols_.begin(), jac_cols_.end(), cols);
}

void GraspProblem::JacobianValues(const double* x, double* values) {
  Update(x);
  const auto at = [&](Family f) { return values + blocks_[f].entries.first; };
  const int written[] = {ContactJacobian(at(kContacts)), AngleJacobian(x, at(kAngle)),
                         DexterityJacobian(at(kDexterity)), StepJacobian(at(kStep)),
                         ObjectJacobian(x, at(kObject)), ApproachJacobian(at(kApproach)),
                         RegionJacobian(at(kRegion))};
  for (int f = 0; f < kNumFamilies; ++f)
    GRASP_CHECK_LOGIC(written[f] == blocks_[f].entries.count, "row family " << f << " wrote " << written[f]
                                                                            << " Jacobian entries, not "
                                                                            << blocks_[f].entries.count);
}

void GraspProblem::HessianStructure(int* rows, int* cols) const {
  std::copy(hess_rows_.begin(), hess_rows_.end(), rows);
  std::copy(hess_cols_.begin(), hess_cols_.end(), cols);
}

// The dexterity, step and region rows and the slacks' rows are linear: no Hessian terms.
void GraspProblem::HessianValues(const double* x, const double* lambda, double* values) {
  Update(x);
  std::fill(values, values + nnz_hessian(), 0.0);
  ContactHessian(lambda, values);
  AngleHessian(lambda, values);
  ApproachHessian(lambda, values);
  if (num_object_rows() > 0) ObjectHessian(x, lambda, values);
}

}  // namespace grasp
